"""Compiled kernels of InfoMCTS (numba), and their references in plain numpy / Python.

One iteration of the search is a few dozen small steps (a descent, one expansion, a round or two
of rollouts, their rewards, a backup); in numpy each step costs a handful of array operations on
a few elements. These kernels do each step in one call, without temporaries:

* :func:`select` and :func:`uct_child`: the UCT descent over the tree's arrays
  (:class:`~.tree.SearchTree`), and :func:`backprop`: the Patten backup to the root.
* :func:`expansion_front` (and :func:`expansion_drawn`, its draws made here too): an
  expansion's preferred heading, its candidates and their ends
  (:func:`expansion_candidates`) and the features along the first one's leg.
* :func:`rollout_targets` and :func:`rollout_begin` (:func:`rollout_drawn`, the draws made
  here): each rollout step's most novel of its sampled pool locations, the rollouts' states.
* :func:`rollout_round`: the legs of one round of rollout checks (each active rollout's
  candidates for its current step and the chain of preferred steps after the first), and
  :func:`rollout_accept`: each rollout advanced by its checked legs up to the first failure, the
  rejections counted.
* :func:`polyline_samples` (points every reward spacing along polylines, as
  :func:`auvmission.motion.legs.sample_legs` places them), :func:`cell_features` (their whitened
  features, a lookup in the problem's table of every cell's features, as
  ``SurveyProblem.features_w`` does it), :func:`path_farthest` (the farthest-first reward of
  samples against the features on a tree path and their group's earlier samples) and
  :func:`rollout_returns` (each rollout's discounted and undiscounted return); fused, one
  call for all the rollouts of a node (:func:`rollout_rewards`).
* The search's random draws, numpy's own (PCG64, ``random()`` and ``integers(0, n)``, bit for
  bit), made in the kernels from the generator's state (:func:`bits_of`, :func:`store_bits`):
  numpy spends some microseconds on every call of ``Generator.integers``.

The arithmetic is the reference's, operation for operation (squared distances summed feature by
feature in order, sums in the order of the samples, the same libm functions), so the answers are
the same with and without numba. Where the reference is a loop it is the kernel's own source, run
by the interpreter (:data:`AVAILABLE` False: numba is not installed).
"""

from __future__ import annotations

import math

import numpy as np

from ...motion.kernels import farthest_first_numpy
from ...motion.legs import sample_legs

try:  # numba is optional: the references give the same answers, more slowly
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

#: Whether the compiled kernels run here.
AVAILABLE = numba is not None

_TWO_PI = 2.0 * math.pi
#: Legs per rollout and round beyond its chain: the step's candidates (the preferred heading
#: and its 15 alternatives).
MAX_CANDIDATES = 16
#: Length of the rejection tally (indexed by the constraints' reason code).
N_CODES = 64


# ---------------------------------------------------------------------- random numbers
# The search's random draws, made in the kernels: numpy's PCG64 (the generator of
# ``np.random.default_rng``) and its draws, bit for bit: ``random()`` (53 random bits of the
# next 64-bit output) and ``integers(0, n)`` (Lemire's bounded method on the 32-bit outputs,
# each 64-bit output giving two, as numpy buffers them). The state is read from the
# generator (:func:`bits_of`) and written back when the search is done (:func:`store_bits`),
# so the generator goes on as if numpy had drawn them.
def _mulhi(a, b):
    """The high 64 bits of the 128-bit product of two unsigned 64-bit integers."""
    m32 = np.uint64(0xFFFFFFFF)
    s32 = np.uint64(32)
    a_lo = a & m32
    a_hi = a >> s32
    b_lo = b & m32
    b_hi = b >> s32
    p0 = a_lo * b_lo
    p1 = a_lo * b_hi
    p2 = a_hi * b_lo
    mid = (p0 >> s32) + (p1 & m32) + (p2 & m32)
    return a_hi * b_hi + (p1 >> s32) + (p2 >> s32) + (mid >> s32)


def _next64(bits):
    """PCG64's next output: the 128-bit LCG step (``bits[0:2]`` the state, high word first,
    ``bits[2:4]`` the increment), then the XSL-RR output."""
    mh = np.uint64(2549297995355413924)
    ml = np.uint64(4865540595714422341)
    hi = bits[0]
    lo = bits[1]
    nlo = lo * ml
    nhi = _mulhi(lo, ml) + hi * ml + lo * mh
    lo2 = nlo + bits[3]
    carry = np.uint64(1) if lo2 < nlo else np.uint64(0)
    hi2 = nhi + bits[2] + carry
    bits[0] = hi2
    bits[1] = lo2
    x = hi2 ^ lo2
    rot = hi2 >> np.uint64(58)
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


def _next32(bits):
    """The next 32-bit output: the high half of the last 64-bit one when it is kept
    (``bits[4]``, ``bits[5]``), else the low half of a new one."""
    if bits[4] != np.uint64(0):
        bits[4] = np.uint64(0)
        return bits[5]
    nxt = _next64(bits)
    bits[4] = np.uint64(1)
    bits[5] = nxt >> np.uint64(32)
    return nxt & np.uint64(0xFFFFFFFF)


def _draw_double(bits):
    """``Generator.random()``."""
    return float(_next64(bits) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


def _draw_below(bits, n):
    """``Generator.integers(0, n)`` as one of an array's draws (1 <= n <= 2**32)."""
    rng = np.uint64(n - 1)
    if rng == np.uint64(0):
        return 0
    if rng == np.uint64(0xFFFFFFFF):
        return np.int64(_next32(bits))
    rng_excl = rng + np.uint64(1)
    m = _next32(bits) * rng_excl
    leftover = m & np.uint64(0xFFFFFFFF)
    if leftover < rng_excl:
        threshold = (np.uint64(0xFFFFFFFF) - rng) % rng_excl
        while leftover < threshold:
            m = _next32(bits) * rng_excl
            leftover = m & np.uint64(0xFFFFFFFF)
    return np.int64(m >> np.uint64(32))


def _draws(bits, n_double, n_below, below):
    """``n_double`` of ``random()``, then ``n_below`` of ``integers(0, below)`` (the kernels'
    draws, for the tests)."""
    d = np.empty(n_double)
    for i in range(n_double):
        d[i] = _draw_double(bits)
    k = np.empty(n_below, dtype=np.int64)
    for i in range(n_below):
        k[i] = _draw_below(bits, below)
    return d, k


def bits_of(rng):
    """The state of ``rng`` for the kernels' draws (uint64: state high, low, increment high,
    low, whether a 32-bit half is kept, that half), or None when it is not a PCG64 generator
    (the draws are then numpy's own, or numba is not installed)."""
    if not AVAILABLE or type(getattr(rng, "bit_generator", None)) is not np.random.PCG64:
        return None
    st = rng.bit_generator.state
    s, inc = int(st["state"]["state"]), int(st["state"]["inc"])
    m = (1 << 64) - 1
    return np.array([s >> 64, s & m, inc >> 64, inc & m, int(st["has_uint32"]),
                     int(st["uinteger"])], dtype=np.uint64)


def store_bits(rng, bits) -> None:
    """Write the kernels' state back to ``rng`` (see :func:`bits_of`)."""
    if bits is None:
        return
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": (int(bits[0]) << 64) | int(bits[1]),
                  "inc": (int(bits[2]) << 64) | int(bits[3])},
        "has_uint32": int(bits[4]), "uinteger": int(bits[5])}


# ---------------------------------------------------------------------- the tree
def _uct_child(u, c_uct, first_kid, next_sib, dead, N, Q, depth, max_q_depth, max_return,
               root_norm):
    """The live child of ``u`` maximising ``Qn + c_uct sqrt(ln N_u / N_c)`` (first on ties), -1
    when none is live; ``Qn`` is Q over the running max of its depth (``root_norm``: over the
    running max return), clipped to [0, 1]."""
    best = -1
    best_v = -np.inf
    log_n = math.log(max(N[u], 1))
    c = first_kid[u]
    if root_norm:
        m = max_return
    elif c >= 0:  # siblings share a depth
        m = max_q_depth[depth[c]]
    else:
        m = 0.0
    while c >= 0:
        if not dead[c]:
            if m <= 0.0:
                q = 0.0
            else:
                q = min(max(Q[c] / m, 0.0), 1.0)
            v = q + c_uct * math.sqrt(log_n / N[c])
            if v > best_v:
                best = c
                best_v = v
        c = next_sib[c]
    return best


def _select(closed, dead, n_kids, first_kid, next_sib, cost, depth, N, Q, max_q_depth,
            max_return, root_norm, c_uct, max_children, budget, tiny, min_step):
    """The node to expand: from the root, the first node on the UCT descent with fewer than
    ``max_children`` children, not closed and with budget for one more step; a node whose
    children are all dead is marked dead and the descent starts again. -1 when the root is
    dead (nothing is left to expand)."""
    u = 0
    while True:
        if dead[0]:
            return -1
        if (not closed[u] and n_kids[u] < max_children
                and budget - cost[u] - tiny >= min_step):
            return u
        c = _uct_child(u, c_uct, first_kid, next_sib, dead, N, Q, depth, max_q_depth,
                       max_return, root_norm)
        if c < 0:
            dead[u] = True
            u = 0
            continue
        u = c


def uct_child_numpy(u, c_uct, first_kid, next_sib, dead, N, Q, depth, max_q_depth, max_return,
                    root_norm):
    """:func:`uct_child` in numpy (the reference)."""
    kids = []
    c = int(first_kid[u])
    while c >= 0:
        kids.append(c)
        c = int(next_sib[c])
    kids = np.asarray(kids, dtype=np.int64)
    live = kids[~dead[kids]] if kids.size else kids
    if not live.size:
        return -1
    m = max_return if root_norm else float(max_q_depth[depth[kids[0]]])
    q = np.zeros(live.size) if m <= 0.0 else np.minimum(np.maximum(Q[live] / m, 0.0), 1.0)
    v = q + c_uct * np.sqrt(math.log(max(int(N[u]), 1)) / N[live])
    return int(live[int(np.argmax(v))])


def select_numpy(closed, dead, n_kids, first_kid, next_sib, cost, depth, N, Q, max_q_depth,
                 max_return, root_norm, c_uct, max_children, budget, tiny, min_step):
    """:func:`select` by :func:`uct_child_numpy` (the reference)."""
    u = 0
    while True:
        if dead[0]:
            return -1
        if (not closed[u] and n_kids[u] < max_children
                and budget - cost[u] - tiny >= min_step):
            return u
        c = uct_child_numpy(u, c_uct, first_kid, next_sib, dead, N, Q, depth, max_q_depth,
                            max_return, root_norm)
        if c < 0:
            dead[u] = True
            u = 0
            continue
        u = c


def _backprop(v, r_v, parent, depth, first_kid, next_sib, N, Q, R, r, eta_pow, max_q_depth):
    """Set the simulation value of the new node ``v`` and update Q up to the root (the Patten
    backup, see :mod:`.tree`), and the running max of Q per depth."""
    r[v] = r_v
    u = v
    while u >= 0:
        N[u] += 1
        s = r[u]
        c = first_kid[u]
        while c >= 0:
            s += N[c] * Q[c]
            c = next_sib[c]
        d = depth[u]
        q = eta_pow[d] * R[u] + s / N[u]
        Q[u] = q
        if q > max_q_depth[d]:
            max_q_depth[d] = q
        u = parent[u]


# ---------------------------------------------------------------------- the policy
def _wrap(a):
    return (a + math.pi) % _TWO_PI - math.pi


def _angle_diff(a, b):
    return abs((a - b + math.pi) % _TWO_PI - math.pi)


def _preferred(x, y, h, aim, tx, ty, u, mt):
    """:meth:`.rollouts.Policy.preferred` with the turn limit ``mt`` of the step given."""
    has_h = not math.isnan(h)
    if aim:
        hp = math.atan2(tx - x, ty - y)
        if has_h:
            dh = (hp - h + math.pi) % _TWO_PI - math.pi
            if dh > mt:
                hp = h + mt
            elif dh < -mt:
                hp = h - mt
    elif has_h:
        hp = h + (2.0 * u - 1.0) * mt
    else:
        hp = u * _TWO_PI
    return (hp + math.pi) % _TWO_PI - math.pi


def _expansion_candidates(hp, h, mt, alt, sib, min_sib, x, y, length, cand, ends):
    """The preferred heading ``hp`` then ``hp + alt`` (wrapped), those within ``mt`` of ``h``
    (none dropped when ``h`` is NaN) and at least ``min_sib`` (less 1e-12) from every heading
    of ``sib``, written to ``cand`` with their ends at ``length`` from (x, y); returns how
    many."""
    n = 0
    has_h = not math.isnan(h)
    lim = min_sib - 1e-12
    for j in range(alt.shape[0] + 1):
        c = _wrap(hp + (0.0 if j == 0 else alt[j - 1]))
        if has_h and not _angle_diff(c, h) <= mt:
            continue
        keep = True
        for s in range(sib.shape[0]):
            if not _angle_diff(c, sib[s]) >= lim:
                keep = False
                break
        if not keep:
            continue
        cand[n] = c
        ends[n, 0] = x + length * math.sin(c)
        ends[n, 1] = y + length * math.cos(c)
        n += 1
    return n


def expansion_candidates_numpy(hp, h, mt, alt, sib, min_sib, x, y, length):
    """:func:`expansion_candidates` in numpy (the reference: ``Policy.candidates``' arithmetic)."""
    cand = (hp + np.concatenate([[0.0], alt]) + math.pi) % _TWO_PI - math.pi
    keep = np.ones(len(cand), dtype=bool)
    if not math.isnan(h):
        keep &= np.abs(np.mod(cand - h + math.pi, _TWO_PI) - math.pi) <= mt
    if len(sib):
        diff = np.abs(np.mod(cand[:, None] - np.asarray(sib)[None, :] + math.pi, _TWO_PI)
                      - math.pi)
        keep &= (diff >= min_sib - 1e-12).all(axis=1)
    cand = cand[keep]
    return cand, np.column_stack([x + length * np.sin(cand), y + length * np.cos(cand)])


def _expansion_front(x, y, h, length, mt, aim, idx, uu, pool_sq, pool_xy, alt, heading,
                     first_kid, next_sib, u, min_sib, spacing, table, geo, cand, ends):
    """An expansion of node ``u`` at (x, y) with incoming heading ``h``, one step of
    ``length`` (turn limit ``mt``): the preferred heading (towards the most novel of the pool
    locations ``idx`` when ``aim``, else the random turn ``uu``), its candidates and their
    ends (:func:`_expansion_candidates`, the siblings' headings from the tree) written to
    ``cand`` and ``ends``, and the features along the first candidate's leg
    (:func:`_line_features`). Returns (candidates, those features)."""
    tx = ty = 0.0
    if aim:
        best = idx[0]
        for a in range(1, idx.shape[0]):
            if pool_sq[idx[a]] > pool_sq[best]:
                best = idx[a]
        tx, ty = pool_xy[best, 0], pool_xy[best, 1]
    hp = _preferred(x, y, h, aim, tx, ty, uu, mt)
    n_sib = 0
    c = first_kid[u]
    while c >= 0:
        n_sib += 1
        c = next_sib[c]
    sib = np.empty(n_sib)
    c = first_kid[u]
    q = 0
    while c >= 0:
        sib[q] = heading[c]
        q += 1
        c = next_sib[c]
    n = _expansion_candidates(hp, h, mt, alt, sib, min_sib, x, y, length, cand, ends)
    if n == 0:
        return 0, np.empty((0, table.shape[1]))
    first = np.empty((1, 2))
    first[0, 0] = ends[0, 0]
    first[0, 1] = ends[0, 1]
    return n, _line_features(x, y, first, spacing, table, geo, False)


def _expansion_drawn(bits, p_aim, n_pool, n_aim, x, y, h, length, mt, pool_sq, pool_xy, alt,
                     heading, first_kid, next_sib, u, min_sib, spacing, table, geo, cand, ends):
    """:func:`_expansion_front` with its draws made here, in the search's order: whether to
    aim (``random() < p_aim``), ``n_aim`` pool locations (``integers(0, n_pool, n_aim)``), the
    random turn (``random()``)."""
    aim = _draw_double(bits) < p_aim
    idx = np.empty(n_aim, dtype=np.int64)
    for a in range(n_aim):
        idx[a] = _draw_below(bits, n_pool)
    uu = _draw_double(bits)
    return _expansion_front(x, y, h, length, mt, aim, idx, uu, pool_sq, pool_xy, alt, heading,
                            first_kid, next_sib, u, min_sib, spacing, table, geo, cand, ends)


def _rollout_drawn(bits, p_aim, n_pool, n_aim, n, k, aim, uu, d2, xy, x0, y0, h0, c0,
                   retries, tgt, st, ist, pre_p1, pre_h, pre_cost, pre_x, pre_y, p0, p1, hin,
                   along):
    """:func:`_rollout_begin` for ``n`` rollouts of up to ``k`` steps with their draws made
    here, in the search's order: every step's aim (``random((n, k)) < p_aim``, to ``aim``),
    its ``n_aim`` pool locations (``integers(0, n_pool, (n, k, n_aim))``, each step's target
    the most novel of its own) and its random turn (``random((n, k))``, to ``uu``)."""
    for i in range(n):
        for q in range(k):
            aim[i, q] = _draw_double(bits) < p_aim
    for i in range(n):
        for q in range(k):
            best = _draw_below(bits, n_pool)
            bv = d2[best]
            for a in range(1, n_aim):
                j = _draw_below(bits, n_pool)
                if d2[j] > bv:
                    best = j
                    bv = d2[j]
            tgt[i, q, 0] = xy[best, 0]
            tgt[i, q, 1] = xy[best, 1]
    for i in range(n):
        for q in range(k):
            uu[i, q] = _draw_double(bits)
    _start_states(n, x0, y0, h0, c0, retries, st, ist, pre_p1, pre_h, pre_cost, pre_x, pre_y,
                  p0, p1, hin, along)


# ---------------------------------------------------------------------- rollouts
def _rollout_targets(idx, d2, xy, out):
    """Per rollout step (i, k): the pool location ``xy[j]`` of the highest ``d2[j]`` among
    ``j`` in ``idx[i, k]`` (the first on ties)."""
    for i in range(idx.shape[0]):
        for k in range(idx.shape[1]):
            best = idx[i, k, 0]
            bv = d2[best]
            for a in range(1, idx.shape[2]):
                j = idx[i, k, a]
                if d2[j] > bv:
                    best = j
                    bv = d2[j]
            out[i, k, 0] = xy[best, 0]
            out[i, k, 1] = xy[best, 1]
    return out


def rollout_targets_numpy(idx, d2, xy):
    """:func:`rollout_targets` in numpy (the reference)."""
    best = np.argmax(d2[idx], axis=2)
    return xy[np.take_along_axis(idx, best[..., None], axis=2)[..., 0]]


def _start_states(n, x0, y0, h0, c0, retries, st, ist, pre_p1, pre_h, pre_cost, pre_x, pre_y,
                  p0, p1, hin, along):
    """The states of ``n`` rollouts from (x0, y0) on heading h0 after c0 metres (``st``: x, y,
    heading, cost; ``ist``: steps, retry mode, retries left), and the extra legs of the first
    round, (pre_x, pre_y) -> ``pre_p1[j]`` entered on ``pre_h`` after ``pre_cost`` metres, in
    the first rows of the leg buffers."""
    for i in range(n):
        st[i, 0] = x0
        st[i, 1] = y0
        st[i, 2] = h0
        st[i, 3] = c0
        ist[i, 0] = 0
        ist[i, 1] = 0
        ist[i, 2] = retries
    for j in range(pre_p1.shape[0]):
        p0[j, 0] = pre_x
        p0[j, 1] = pre_y
        p1[j, 0] = pre_p1[j, 0]
        p1[j, 1] = pre_p1[j, 1]
        hin[j] = pre_h
        along[j] = pre_cost


def _rollout_begin(idx, d2, xy, x0, y0, h0, c0, retries, tgt, st, ist, pre_p1, pre_h,
                   pre_cost, pre_x, pre_y, p0, p1, hin, along):
    """The start of ``idx.shape[0]`` rollouts, written to the workspace: each step's target
    (:func:`_rollout_targets`) to ``tgt``, the states and the first round's extra legs
    (:func:`_start_states`)."""
    _rollout_targets(idx, d2, xy, tgt)
    _start_states(idx.shape[0], x0, y0, h0, c0, retries, st, ist, pre_p1, pre_h, pre_cost,
                  pre_x, pre_y, p0, p1, hin, along)


def _turn_limit(length, pol, short, i):
    """The turn limit of a step of ``length``: ``pol[4]`` for a whole step (``pol[0]``); for a
    shorter one ``min(2 atan(length / (2 pol[5])), pol[6]) * pol[7]`` where ``pol[8]`` (the
    constraints' limit is that formula), else ``short[i, 1]`` when ``short[i, 0]`` is this
    length; NaN when it must be asked for."""
    if length == pol[0]:
        return pol[4]
    if pol[8] != 0.0:
        return min(2.0 * math.atan(length / (2.0 * pol[5])), pol[6]) * pol[7]
    if length == short[i, 0]:
        return short[i, 1]
    return np.nan


def _turn_formula(lengths, r, tol, keep):
    """The formula of :func:`_turn_limit` for many lengths."""
    out = np.empty(lengths.shape[0])
    for q in range(lengths.shape[0]):
        out[q] = min(2.0 * math.atan(lengths[q] / (2.0 * r)), tol) * keep
    return out


def _rollout_round(active, n_act, st, ist, aim, uu, tgt, k_max, horizon, pol, alt, short, n0,
                   p0, p1, hin, along, lh, plan):
    """The legs of one round of rollout checks, written from row ``n0`` of ``p0``, ``p1``
    (starts, ends), ``hin`` (incoming headings), ``along`` (distance flown before) and ``lh``
    (the leg's own heading): for each of the first ``n_act`` rollouts of ``active``, its
    current step's candidates (the preferred heading; its alternatives within the turn limit
    in retry mode) and the chain of preferred steps after the first candidate, up to
    ``horizon`` steps and ``k_max`` in all. ``plan[i]`` = (first row, candidates, chain legs).

    State per rollout: ``st[i]`` = (x, y, heading, cost), ``ist[i]`` = (steps, retry mode,
    retries left). ``pol`` = (step, min step, budget, budget slack, turn limit of a whole
    step, turn radius, turn tolerance, 1 - turn margin, whether the formula gives the turn
    limit of a shorter step). The turn limit of a shorter (last) step is
    :func:`_turn_limit`'s; a rollout whose limit must be asked for gets its length in
    ``short[i, 2]`` (NaN when none is needed) and no legs this call (its rows are still
    taken). Returns (rows written after ``n0``, rollouts that need a turn limit)."""
    step, min_step, budget, tiny = pol[0], pol[1], pol[2], pol[3]
    n = n0
    n_need = 0
    for a in range(n_act):
        i = active[a]
        short[i, 2] = np.nan
        x, y, h, cost = st[i, 0], st[i, 1], st[i, 2], st[i, 3]
        k = ist[i, 0]
        rem = budget - cost - tiny
        length = rem if rem < step else step
        mt = _turn_limit(length, pol, short, i)
        if math.isnan(mt):
            short[i, 2] = length
            n_need += 1
            plan[i, 0] = n
            plan[i, 1] = 0
            plan[i, 2] = 0
            continue
        hp = _preferred(x, y, h, aim[i, k], tgt[i, k, 0], tgt[i, k, 1], uu[i, k], mt)
        first = n
        if ist[i, 1]:  # retry mode: the alternatives within the turn limit
            for j in range(alt.shape[0]):
                c = _wrap(hp + alt[j])
                if math.isnan(h) or _angle_diff(c, h) <= mt:
                    p0[n, 0] = x
                    p0[n, 1] = y
                    p1[n, 0] = x + length * math.sin(c)
                    p1[n, 1] = y + length * math.cos(c)
                    hin[n] = h
                    along[n] = cost
                    lh[n] = c
                    n += 1
        else:
            p0[n, 0] = x
            p0[n, 1] = y
            p1[n, 0] = x + length * math.sin(hp)
            p1[n, 1] = y + length * math.cos(hp)
            hin[n] = h
            along[n] = cost
            lh[n] = hp
            n += 1
        n_c = n - first
        n_ch = 0
        if n_c:
            cx, cy, ch = p1[first, 0], p1[first, 1], lh[first]
            ccost = cost + np.hypot(cx - x, cy - y)
            kk = k + 1
            k_stop = min(k_max, k + horizon)
            while kk < k_stop:
                rem = budget - ccost - tiny
                if rem < min_step:
                    break
                ln = step if step < rem else rem
                mt = _turn_limit(ln, pol, short, i)
                if math.isnan(mt):
                    short[i, 2] = ln
                    n_need += 1
                    break
                hn = _preferred(cx, cy, ch, aim[i, kk], tgt[i, kk, 0], tgt[i, kk, 1], uu[i, kk],
                                mt)
                nx = cx + ln * math.sin(hn)
                ny = cy + ln * math.cos(hn)
                p0[n, 0] = cx
                p0[n, 1] = cy
                p1[n, 0] = nx
                p1[n, 1] = ny
                hin[n] = ch
                along[n] = ccost
                lh[n] = hn
                n += 1
                n_ch += 1
                ccost += np.hypot(nx - cx, ny - cy)
                cx, cy, ch = nx, ny, hn
                kk += 1
        plan[i, 0] = first
        plan[i, 1] = n_c
        plan[i, 2] = n_ch
    return n - n0, n_need


def _advance(i, st, ist, wps, x1, y1, heading):
    st[i, 3] += np.hypot(x1 - st[i, 0], y1 - st[i, 1])
    st[i, 0] = x1
    st[i, 1] = y1
    st[i, 2] = heading
    k = ist[i, 0]
    wps[i, k, 0] = x1
    wps[i, k, 1] = y1
    ist[i, 0] = k + 1


def _rollout_accept(active, n_act, st, ist, wps, plan, codes, p1, lh, k_max, pol, rej, still):
    """Advance each of the first ``n_act`` rollouts of ``active`` by its checked legs
    (``codes``: 0 = valid) up to the first failure: the first valid candidate, then, when that
    is the preferred one, the chain up to its first failure; a rollout that meets an obstacle
    with retries left tries the alternatives next round. The rejections met are counted in
    ``rej`` (by code); the rollouts that go on are written to ``still``; returns how many."""
    min_step, budget, tiny = pol[1], pol[2], pol[3]
    n_still = 0
    for a in range(n_act):
        i = active[a]
        first, n_c, n_ch = plan[i, 0], plan[i, 1], plan[i, 2]
        j = -1
        for q in range(n_c):
            if codes[first + q] == 0:
                j = q
                break
        if j < 0:
            for q in range(n_c):
                rej[codes[first + q]] += 1
            if not ist[i, 1] and ist[i, 2] > 0:  # an obstacle: the alternatives next round
                ist[i, 1] = 1
                ist[i, 2] -= 1
                still[n_still] = i
                n_still += 1
            continue  # else the rollout ends here
        for q in range(j):
            rej[codes[first + q]] += 1
        _advance(i, st, ist, wps, p1[first + j, 0], p1[first + j, 1], lh[first + j])
        ist[i, 1] = 0
        if j == 0 and n_ch > 0:
            c0 = first + n_c
            n_ok = 0
            while n_ok < n_ch and codes[c0 + n_ok] == 0:
                n_ok += 1
            if n_ok < n_ch:
                rej[codes[c0 + n_ok]] += 1
            for q in range(n_ok):
                _advance(i, st, ist, wps, p1[c0 + q, 0], p1[c0 + q, 1], lh[c0 + q])
            if n_ok < n_ch:  # the chain hit an obstacle
                if ist[i, 2] > 0:
                    ist[i, 1] = 1
                    ist[i, 2] -= 1
                else:
                    continue
        if budget - st[i, 3] - tiny >= min_step and ist[i, 0] < k_max:
            still[n_still] = i
            n_still += 1
    rej[0] = 0
    return n_still


# ---------------------------------------------------------------------- samples and rewards
def _polyline_samples(ox, oy, wps, n_wp, spacing):
    """Points every ``spacing`` along polylines: polyline ``i`` runs from (ox[i], oy[i])
    through ``wps[i, :n_wp[i]]``; each leg ``p0 -> p1`` gets ``max(ceil(|p1 - p0| / spacing),
    1)`` equal steps, its end included, its start not (:func:`~auvmission.motion.legs.sample_legs`'
    arithmetic). Returns (points (m, 2), samples per leg (legs in polyline order), each
    polyline's first sample and the end (n + 1,))."""
    n_legs = 0
    for i in range(n_wp.shape[0]):
        n_legs += n_wp[i]
    counts = np.empty(n_legs, dtype=np.int64)
    total = 0
    leg = 0
    for i in range(n_wp.shape[0]):
        x0, y0 = ox[i], oy[i]
        for k in range(n_wp[i]):
            x1, y1 = wps[i, k, 0], wps[i, k, 1]
            s = max(math.ceil(np.hypot(x1 - x0, y1 - y0) / spacing), 1)
            counts[leg] = s
            total += s
            leg += 1
            x0, y0 = x1, y1
    pts = np.empty((total, 2))
    bounds = np.empty(n_wp.shape[0] + 1, dtype=np.int64)
    m = 0
    leg = 0
    for i in range(n_wp.shape[0]):
        bounds[i] = m
        x0, y0 = ox[i], oy[i]
        for k in range(n_wp[i]):
            x1, y1 = wps[i, k, 0], wps[i, k, 1]
            dx = x1 - x0
            dy = y1 - y0
            s = counts[leg]
            for q in range(1, s + 1):
                t = q / s
                pts[m, 0] = x0 + t * dx
                pts[m, 1] = y0 + t * dy
                m += 1
            leg += 1
            x0, y0 = x1, y1
    bounds[n_wp.shape[0]] = m
    return pts, counts, bounds


def polyline_samples_numpy(ox, oy, wps, n_wp, spacing):
    """:func:`polyline_samples` by :func:`~auvmission.motion.legs.sample_legs` (the reference)."""
    p0s, p1s = [], []
    for i in range(len(n_wp)):
        w = wps[i, :n_wp[i]]
        p1s.append(w)
        p0s.append(np.vstack([[ox[i], oy[i]], w[:-1]]) if len(w) else w)
    p0s = np.concatenate(p0s) if p0s else np.zeros((0, 2))
    p1s = np.concatenate(p1s) if p1s else np.zeros((0, 2))
    pts, counts = sample_legs(p0s, p1s, spacing)
    owner = np.repeat(np.arange(len(n_wp)), n_wp)
    per = np.bincount(owner, weights=counts, minlength=len(n_wp)).astype(np.int64)
    return pts, counts, np.concatenate([[0], np.cumsum(per)]).astype(np.int64)


def _cell_features(pts, table, geo, out):
    """The row of ``table`` of the cell holding each point (its last row, NaN, off the raster):
    ``geo`` = (c, a, f, e, rows, cols), the raster's transform and shape."""
    c0, a, f0, e = geo[0], geo[1], geo[2], geo[3]
    rows, cols = int(geo[4]), int(geo[5])
    off = table.shape[0] - 1
    d = table.shape[1]
    for s in range(pts.shape[0]):
        col = math.floor((pts[s, 0] - c0) / a)
        row = math.floor((pts[s, 1] - f0) / e)
        if row < 0 or row >= rows or col < 0 or col >= cols:
            j = off
        else:
            j = row * cols + col
        for k in range(d):
            out[s, k] = table[j, k]
    return out


def cell_features_numpy(pts, table, geo):
    """:func:`cell_features` in numpy (the reference: ``SurveyProblem.features_w``'s lookup)."""
    c0, a, f0, e, rows, cols = geo
    col = np.floor((pts[:, 0] - c0) / a).astype(np.int64)
    row = np.floor((pts[:, 1] - f0) / e).astype(np.int64)
    out = (row < 0) | (row >= int(rows)) | (col < 0) | (col >= int(cols))
    return table[np.where(out, len(table) - 1, row * int(cols) + col)]


def _path_farthest(z, good, bounds, store, parent, f_lo, f_hi, node, out):
    """Per row of ``z`` in each group ``bounds[g]:bounds[g + 1]``: the distance to the nearest of
    the features on the path of tree node ``node`` (``store[f_lo[a]:f_hi[a]]`` for ``a`` the
    node and its ancestors, by ``parent``) and of the group's earlier ``good`` rows; 0 for rows
    that are not ``good``, inf where nothing is before them. The samples run in the vector
    lanes (transposed), the path's features one at a time."""
    n, d = z.shape
    zt = np.empty((d, n))
    for s in range(n):
        for k in range(d):
            zt[k, s] = z[s, k]
    best = np.full(n, np.inf)
    acc = np.empty(n)
    a = node
    while a >= 0:
        for p in range(f_lo[a], f_hi[a]):
            c = store[p, 0]
            for s in range(n):
                t = zt[0, s] - c
                acc[s] = t * t
            for k in range(1, d):
                c = store[p, k]
                for s in range(n):
                    t = zt[k, s] - c
                    acc[s] = acc[s] + t * t
            for s in range(n):
                if acc[s] < best[s]:
                    best[s] = acc[s]
        a = parent[a]
    for g in range(bounds.shape[0] - 1):
        hi = bounds[g + 1]
        for j in range(bounds[g], hi):
            if not good[j]:
                continue
            lo = j + 1
            c = z[j, 0]
            for s in range(lo, hi):
                t = zt[0, s] - c
                acc[s] = t * t
            for k in range(1, d):
                c = z[j, k]
                for s in range(lo, hi):
                    t = zt[k, s] - c
                    acc[s] = acc[s] + t * t
            for s in range(lo, hi):
                if acc[s] < best[s]:
                    best[s] = acc[s]
    for s in range(n):
        out[s] = math.sqrt(best[s]) if good[s] else 0.0
    return out


def path_farthest_numpy(z, good, bounds, store, parent, f_lo, f_hi, node):
    """:func:`path_farthest` by :func:`~auvmission.motion.kernels.farthest_first_numpy` against
    the path's features gathered (the reference)."""
    rows = []
    a = int(node)
    while a >= 0:
        rows.append(store[f_lo[a]:f_hi[a]])
        a = int(parent[a])
    prefix = np.concatenate(rows) if rows else np.zeros((0, z.shape[1]))
    zs = np.where(good[:, None], z, 0.0)
    return farthest_first_numpy(zs, good, prefix.reshape(-1, z.shape[1]), bounds)


def _rollout_returns(per_sample, counts, n_wp, eta_pow, tau, disc, undisc):
    """Each rollout's discounted and undiscounted return from the rewards of its samples
    (``counts`` per leg, ``n_wp`` legs per rollout, in order): a leg's reward is the sum of its
    samples' (non-finite ones count 0), the rollout's k-th leg is discounted by
    ``eta_pow[tau + 1 + k]``; sums in order."""
    s = 0
    leg = 0
    for i in range(n_wp.shape[0]):
        dsum = 0.0
        usum = 0.0
        for k in range(n_wp[i]):
            lr = 0.0
            for q in range(counts[leg]):
                v = per_sample[s]
                if math.isfinite(v):
                    lr += v
                s += 1
            dsum += eta_pow[tau + 1 + k] * lr
            usum += lr
            leg += 1
        disc[i] = dsum
        undisc[i] = usum


def rollout_returns_numpy(per_sample, counts, n_wp, eta_pow, tau):
    """:func:`rollout_returns` by ``np.bincount`` (the reference: the rewards' old arithmetic)."""
    n_roll = len(n_wp)
    per_sample = np.where(np.isfinite(per_sample), per_sample, 0.0)
    leg_of = np.repeat(np.arange(len(counts)), counts)
    owner = np.repeat(np.arange(n_roll), n_wp)
    kidx = np.concatenate([np.arange(n) for n in n_wp]) if n_roll else np.zeros(0, np.int64)
    leg_reward = np.bincount(leg_of, weights=per_sample, minlength=len(counts))
    w = eta_pow[tau + 1 + kidx.astype(np.int64)]
    return (np.bincount(owner, weights=w * leg_reward, minlength=n_roll),
            np.bincount(owner, weights=leg_reward, minlength=n_roll))


# ---------------------------------------------------------------------- fused steps
def _line_features(ox, oy, wps, spacing, table, geo, with_origin):
    """The features with values (finite rows) of the cells of the samples along one polyline
    from (ox, oy) through ``wps`` (k, 2) (:func:`_polyline_samples`, :func:`_cell_features`),
    the origin's first when ``with_origin``."""
    k = wps.shape[0]
    line = np.empty((1, k, 2))
    for q in range(k):
        line[0, q, 0] = wps[q, 0]
        line[0, q, 1] = wps[q, 1]
    n_wp = np.full(1, k, dtype=np.int64)
    pts, _, _ = _polyline_samples(np.full(1, ox), np.full(1, oy), line, n_wp, spacing)
    first = 1 if with_origin else 0
    m = pts.shape[0] + first
    allp = np.empty((m, 2))
    if with_origin:
        allp[0, 0] = ox
        allp[0, 1] = oy
    for s in range(pts.shape[0]):
        allp[first + s, 0] = pts[s, 0]
        allp[first + s, 1] = pts[s, 1]
    z = _cell_features(allp, table, geo, np.empty((m, table.shape[1])))
    return _finite_rows(z)


def _finite_rows(z):
    n, d = z.shape
    keep = 0
    ok = np.empty(n, dtype=np.bool_)
    for s in range(n):
        good = True
        for k in range(d):
            if not math.isfinite(z[s, k]):
                good = False
        ok[s] = good
        if good:
            keep += 1
    out = np.empty((keep, d))
    j = 0
    for s in range(n):
        if ok[s]:
            for k in range(d):
                out[j, k] = z[s, k]
            j += 1
    return out


def _rollout_rewards(ox, oy, wps, n_wp, spacing, table, geo, store, parent, f_lo, f_hi, node,
                     eta_pow, tau, disc, undisc):
    """Each rollout's (discounted, undiscounted) return from (ox, oy) after the path of tree
    node ``node`` (depth ``tau``): :func:`_polyline_samples`, :func:`_cell_features`,
    :func:`_path_farthest` (one group per rollout) and :func:`_rollout_returns` in one call."""
    n = n_wp.shape[0]
    pts, counts, bounds = _polyline_samples(np.full(n, ox), np.full(n, oy), wps, n_wp, spacing)
    m = pts.shape[0]
    z = _cell_features(pts, table, geo, np.empty((m, table.shape[1])))
    good = np.empty(m, dtype=np.bool_)
    for s in range(m):
        g = True
        for k in range(z.shape[1]):
            if not math.isfinite(z[s, k]):
                g = False
        good[s] = g
    per = _path_farthest(z, good, bounds, store, parent, f_lo, f_hi, node, np.empty(m))
    _rollout_returns(per, counts, n_wp, eta_pow, tau, disc, undisc)


def _pairwise_sum(a, lo, n):
    """numpy's sum of ``a[lo:lo + n]`` (``np.add.reduce``: fewer than 8 in order, else eight
    running sums combined in pairs, halves of more than 128 summed apart), the same number."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < n - (n % 8):
            r0 += a[lo + i]
            r1 += a[lo + i + 1]
            r2 += a[lo + i + 2]
            r3 += a[lo + i + 3]
            r4 += a[lo + i + 4]
            r5 += a[lo + i + 5]
            r6 += a[lo + i + 6]
            r7 += a[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_sum(a, lo, n2) + _pairwise_sum(a, lo + n2, n - n2)


def _np_sum(a):
    """``a.sum()`` as numpy computes it."""
    return 0.0 + _pairwise_sum(a, 0, a.shape[0])


def _leg_reward(z, store, parent, f_lo, f_hi, node):
    """A new leg's reward after the path of ``node``: the sum (as numpy's) of its features'
    finite farthest-first rewards (:func:`_path_farthest`, one group)."""
    n = z.shape[0]
    good = np.ones(n, dtype=np.bool_)
    bounds = np.zeros(2, dtype=np.int64)
    bounds[1] = n
    rr = _path_farthest(z, good, bounds, store, parent, f_lo, f_hi, node, np.empty(n))
    keep = np.empty(n)
    m = 0
    for s in range(n):
        if math.isfinite(rr[s]):
            keep[m] = rr[s]
            m += 1
    return _np_sum(keep[:m])


def _score_node(ox, oy, wps, n_wp, spacing, table, geo, store, parent, f_lo, f_hi, v, eta_pow,
                tau, d_v, max_return, depth, first_kid, next_sib, N, Q, R, r, max_q, disc,
                undisc):
    """The simulation of new node ``v`` (at (ox, oy), depth ``tau``, discounted path reward
    ``d_v``) from its rollouts, and its backup: the rollouts' returns
    (:func:`_rollout_rewards`, to ``disc`` and ``undisc``), the running max discounted return
    of a whole path (``max(max_return, d_v + max(disc, 0))``), the best rollout (the first
    highest undiscounted return) and the simulation value (the mean discounted return, as
    numpy's ``mean``; 0 without rollouts) backed up (:func:`_backprop`). Returns (best
    rollout, the running max)."""
    _rollout_rewards(ox, oy, wps, n_wp, spacing, table, geo, store, parent, f_lo, f_hi, v,
                     eta_pow, tau, disc, undisc)
    n = disc.shape[0]
    m = 0.0
    best = 0
    for i in range(n):
        if disc[i] > m:
            m = disc[i]
        if undisc[i] > undisc[best]:
            best = i
    x = d_v + m
    if x > max_return:
        max_return = x
    r_v = _np_sum(disc) / n if n else 0.0
    _backprop(v, r_v, parent, depth, first_kid, next_sib, N, Q, R, r, eta_pow, max_q)
    return best, max_return


# ---------------------------------------------------------------------- compiled entries
if AVAILABLE:
    _f8, _i8, _b1 = numba.float64, numba.int64, numba.boolean
    _f8_1d, _f8_2d, _f8_3d = _f8[::1], _f8[:, ::1], _f8[:, :, ::1]
    _i8_1d, _i8_2d, _i8_3d = _i8[::1], _i8[:, ::1], _i8[:, :, ::1]
    _b1_1d, _b1_2d = _b1[::1], _b1[:, ::1]
    _POL = numba.types.UniTuple(_f8, 9)
    # the helpers, compiled where the kernels call them (and callable from the references)
    _jit_inline = numba.njit(cache=True, nogil=True, inline="always")
    _mulhi = _jit_inline(_mulhi)
    _next64 = _jit_inline(_next64)
    _next32 = _jit_inline(_next32)
    _draw_double = _jit_inline(_draw_double)
    _draw_below = _jit_inline(_draw_below)
    _u8_1d = numba.uint64[::1]
    _draws_compiled = numba.njit(
        numba.types.Tuple((numba.float64[::1], numba.int64[::1]))(
            _u8_1d, numba.int64, numba.int64, numba.int64),
        cache=True, nogil=True)(_draws)
    _preferred = _jit_inline(_preferred)
    _wrap = _jit_inline(_wrap)
    _angle_diff = _jit_inline(_angle_diff)
    _advance = _jit_inline(_advance)
    # One explicit signature each: compiled (or loaded from the cache) at import.
    _uct_compiled = numba.njit(
        _i8(_i8, _f8, _i8_1d, _i8_1d, _b1_1d, _i8_1d, _f8_1d, _i8_1d, _f8_1d, _f8, _b1),
        cache=True, nogil=True)(_uct_child)
    _uct_child = _uct_compiled
    _select_compiled = numba.njit(
        _i8(_b1_1d, _b1_1d, _i8_1d, _i8_1d, _i8_1d, _f8_1d, _i8_1d, _i8_1d, _f8_1d, _f8_1d,
            _f8, _b1, _f8, _i8, _f8, _f8, _f8),
        cache=True, nogil=True)(_select)
    _backprop_compiled = numba.njit(
        numba.void(_i8, _f8, _i8_1d, _i8_1d, _i8_1d, _i8_1d, _i8_1d, _f8_1d, _f8_1d, _f8_1d,
                   _f8_1d, _f8_1d),
        cache=True, nogil=True)(_backprop)
    _candidates_compiled = numba.njit(
        _i8(_f8, _f8, _f8, _f8_1d, _f8_1d, _f8, _f8, _f8, _f8, _f8_1d, _f8_2d),
        cache=True, nogil=True)(_expansion_candidates)
    _targets_compiled = numba.njit(
        _f8_3d(_i8_3d, _f8_1d, _f8_2d, _f8_3d), cache=True, nogil=True)(_rollout_targets)
    _rollout_targets = _targets_compiled
    _start_states = _jit_inline(_start_states)
    _begin_compiled = numba.njit(
        numba.void(_i8_3d, _f8_1d, _f8_2d, _f8, _f8, _f8, _f8, _i8, _f8_3d, _f8_2d, _i8_2d,
                   _f8_2d, _f8, _f8, _f8, _f8, _f8_2d, _f8_2d, _f8_1d, _f8_1d),
        cache=True, nogil=True)(_rollout_begin)
    _turn_limit = _jit_inline(_turn_limit)
    _formula_compiled = numba.njit(_f8_1d(_f8_1d, _f8, _f8, _f8), cache=True,
                                   nogil=True)(_turn_formula)
    _round_compiled = numba.njit(
        numba.types.UniTuple(_i8, 2)(
            _i8_1d, _i8, _f8_2d, _i8_2d, _b1_2d, _f8_2d, _f8_3d, _i8, _i8, _POL, _f8_1d,
            _f8_2d, _i8, _f8_2d, _f8_2d, _f8_1d, _f8_1d, _f8_1d, _i8_2d),
        cache=True, nogil=True)(_rollout_round)
    _accept_compiled = numba.njit(
        _i8(_i8_1d, _i8, _f8_2d, _i8_2d, _f8_3d, _i8_2d, numba.int8[::1], _f8_2d, _f8_1d, _i8,
            _POL, _i8_1d, _i8_1d),
        cache=True, nogil=True)(_rollout_accept)
    _samples_compiled = numba.njit(
        numba.types.Tuple((_f8_2d, _i8_1d, _i8_1d))(_f8_1d, _f8_1d, _f8_3d, _i8_1d, _f8),
        cache=True, nogil=True)(_polyline_samples)
    _cells_compiled = numba.njit(
        _f8_2d(_f8_2d, _f8_2d, numba.types.UniTuple(_f8, 6), _f8_2d),
        cache=True, nogil=True)(_cell_features)
    _farthest_compiled = numba.njit(
        _f8_1d(_f8_2d, _b1_1d, _i8_1d, _f8_2d, _i8_1d, _i8_1d, _i8_1d, _i8, _f8_1d),
        cache=True, nogil=True)(_path_farthest)
    _returns_compiled = numba.njit(
        numba.void(_f8_1d, _i8_1d, _i8_1d, _f8_1d, _i8, _f8_1d, _f8_1d),
        cache=True, nogil=True)(_rollout_returns)
    # the fused steps call the compiled ones
    _polyline_samples, _cell_features = _samples_compiled, _cells_compiled
    _path_farthest, _rollout_returns = _farthest_compiled, _returns_compiled
    _finite_rows = numba.njit(_f8_2d(_f8_2d), cache=True, nogil=True)(_finite_rows)
    _GEO = numba.types.UniTuple(_f8, 6)
    _line_compiled = numba.njit(
        _f8_2d(_f8, _f8, _f8_2d, _f8, _f8_2d, _GEO, _b1), cache=True, nogil=True)(_line_features)
    _expansion_candidates, _line_features = _candidates_compiled, _line_compiled
    _front_compiled = numba.njit(
        numba.types.Tuple((_i8, _f8_2d))(
            _f8, _f8, _f8, _f8, _f8, _b1, _i8_1d, _f8, _f8_1d, _f8_2d, _f8_1d, _f8_1d, _i8_1d,
            _i8_1d, _i8, _f8, _f8, _f8_2d, _GEO, _f8_1d, _f8_2d),
        cache=True, nogil=True)(_expansion_front)
    _expansion_front = _front_compiled
    _expansion_drawn_compiled = numba.njit(
        numba.types.Tuple((_i8, _f8_2d))(
            _u8_1d, _f8, _i8, _i8, _f8, _f8, _f8, _f8, _f8, _f8_1d, _f8_2d, _f8_1d, _f8_1d,
            _i8_1d, _i8_1d, _i8, _f8, _f8, _f8_2d, _GEO, _f8_1d, _f8_2d),
        cache=True, nogil=True)(_expansion_drawn)
    _rollout_drawn_compiled = numba.njit(
        numba.void(_u8_1d, _f8, _i8, _i8, _i8, _i8, _b1_2d, _f8_2d, _f8_1d, _f8_2d, _f8, _f8,
                   _f8, _f8, _i8, _f8_3d, _f8_2d, _i8_2d, _f8_2d, _f8, _f8, _f8, _f8, _f8_2d,
                   _f8_2d, _f8_1d, _f8_1d),
        cache=True, nogil=True)(_rollout_drawn)
    _rewards_compiled = numba.njit(
        numba.void(_f8, _f8, _f8_3d, _i8_1d, _f8, _f8_2d, _GEO, _f8_2d, _i8_1d, _i8_1d, _i8_1d,
                   _i8, _f8_1d, _i8, _f8_1d, _f8_1d),
        cache=True, nogil=True)(_rollout_rewards)
    _pairwise_sum = numba.njit(_f8(_f8_1d, _i8, _i8), cache=True, nogil=True)(_pairwise_sum)
    _np_sum = numba.njit(_f8(_f8_1d), cache=True, nogil=True)(_np_sum)
    _rollout_rewards, _backprop = _rewards_compiled, _backprop_compiled
    _leg_reward_compiled = numba.njit(
        _f8(_f8_2d, _f8_2d, _i8_1d, _i8_1d, _i8_1d, _i8), cache=True, nogil=True)(_leg_reward)
    _score_compiled = numba.njit(
        numba.types.Tuple((_i8, _f8))(
            _f8, _f8, _f8_3d, _i8_1d, _f8, _f8_2d, _GEO, _f8_2d, _i8_1d, _i8_1d, _i8_1d, _i8,
            _f8_1d, _i8, _f8, _f8, _i8_1d, _i8_1d, _i8_1d, _i8_1d, _f8_1d, _f8_1d, _f8_1d,
            _f8_1d, _f8_1d, _f8_1d),
        cache=True, nogil=True)(_score_node)
else:  # pragma: no cover
    _uct_compiled = _select_compiled = _backprop_compiled = _candidates_compiled = None
    _targets_compiled = _round_compiled = _accept_compiled = _samples_compiled = None
    _cells_compiled = _farthest_compiled = _returns_compiled = None
    _line_compiled = _rewards_compiled = _begin_compiled = _formula_compiled = None
    _score_compiled = _leg_reward_compiled = None
    _front_compiled = _expansion_drawn_compiled = _rollout_drawn_compiled = None
    _draws_compiled = None


# ---------------------------------------------------------------------- entries
def uct_child(u, c_uct, first_kid, next_sib, dead, N, Q, depth, max_q_depth, max_return,
              root_norm) -> int:
    """The live child of ``u`` with the highest UCT value (first on ties), -1 when none."""
    args = (int(u), float(c_uct), first_kid, next_sib, dead, N, Q, depth, max_q_depth,
            float(max_return), bool(root_norm))
    if not AVAILABLE:
        return uct_child_numpy(*args)
    return int(_uct_compiled(*args))


def select(closed, dead, n_kids, first_kid, next_sib, cost, depth, N, Q, max_q_depth,
           max_return, root_norm, c_uct, max_children, budget, tiny, min_step) -> int:
    """The node to expand by UCT descent, -1 when nothing is left (see :func:`_select`);
    ``dead`` is updated in place."""
    args = (closed, dead, n_kids, first_kid, next_sib, cost, depth, N, Q, max_q_depth,
            float(max_return), bool(root_norm), float(c_uct), int(max_children), float(budget),
            float(tiny), float(min_step))
    if not AVAILABLE:
        return _select(*args)
    return int(_select_compiled(*args))


def backprop(v, r_v, parent, depth, first_kid, next_sib, N, Q, R, r, eta_pow, max_q_depth):
    """The Patten backup from the new node ``v`` (see :func:`_backprop`), in place."""
    f = _backprop if not AVAILABLE else _backprop_compiled
    f(int(v), float(r_v), parent, depth, first_kid, next_sib, N, Q, R, r, eta_pow, max_q_depth)


def expansion_candidates(hp, h, mt, alt, sib, min_sib, x, y, length):
    """An expansion's candidate headings (the preferred ``hp`` first, then ``hp + alt``, those
    within ``mt`` of the incoming heading ``h`` and at least ``min_sib`` from the siblings'
    headings ``sib``) and their ends (n, 2) at ``length`` from (x, y)."""
    if not AVAILABLE:
        return expansion_candidates_numpy(hp, h, mt, alt, sib, min_sib, x, y, length)
    cand = np.empty(alt.shape[0] + 1)
    ends = np.empty((alt.shape[0] + 1, 2))
    n = _candidates_compiled(float(hp), float(h), float(mt), alt,
                             np.ascontiguousarray(sib, dtype=np.float64), float(min_sib),
                             float(x), float(y), float(length), cand, ends)
    return cand[:n], ends[:n]


def rollout_targets(idx, d2, xy) -> np.ndarray:
    """(r, k, 2): for each rollout step, the location of its most novel sampled pool index."""
    if not AVAILABLE:
        return rollout_targets_numpy(idx, d2, xy)
    return _targets_compiled(idx, d2, xy, np.empty(idx.shape[:2] + (2,)))


def rollout_begin(*args) -> None:
    """Rollouts' start written to a workspace (see :func:`_rollout_begin`)."""
    if not AVAILABLE:
        return _rollout_begin(*args)
    _begin_compiled(*args)


def turn_formula(lengths, r, tol, keep) -> np.ndarray:
    """``min(2 atan(L / (2 r)), tol) * keep`` per length, as :func:`_turn_limit` computes it."""
    lengths = np.ascontiguousarray(lengths, dtype=np.float64)
    if not AVAILABLE:
        return _turn_formula(lengths, float(r), float(tol), float(keep))
    return _formula_compiled(lengths, float(r), float(tol), float(keep))


def expansion_front(x, y, h, length, mt, aim, idx, uu, pool_sq, pool_xy, alt, heading,
                    first_kid, next_sib, u, min_sib, spacing, table, geo, cand, ends):
    """(candidates, features along the first one's leg) of an expansion (see
    :func:`_expansion_front`); ``cand`` and ``ends`` are written."""
    args = (float(x), float(y), float(h), float(length), float(mt), bool(aim), idx, float(uu),
            pool_sq, pool_xy, alt, heading, first_kid, next_sib, int(u), float(min_sib),
            float(spacing), table, geo, cand, ends)
    if not AVAILABLE:
        return _expansion_front(*args)
    return _front_compiled(*args)


def rollout_round(*args):
    """One round's legs (see :func:`_rollout_round`)."""
    if not AVAILABLE:
        return _rollout_round(*args)
    return _round_compiled(*args)


def rollout_accept(*args) -> int:
    """Rollouts advanced by their checked legs (see :func:`_rollout_accept`)."""
    if not AVAILABLE:
        return _rollout_accept(*args)
    return int(_accept_compiled(*args))


def polyline_samples(ox, oy, wps, n_wp, spacing):
    """(points (m, 2), samples per leg, each polyline's first sample and the end) every
    ``spacing`` along polylines (see :func:`_polyline_samples`)."""
    if not AVAILABLE:
        return polyline_samples_numpy(ox, oy, wps, n_wp, spacing)
    return _samples_compiled(ox, oy, wps, n_wp, float(spacing))


def cell_features(pts, table, geo) -> np.ndarray:
    """(m, d) rows of ``table`` of the cells of points ``pts`` (see :func:`_cell_features`)."""
    if not AVAILABLE:
        return cell_features_numpy(pts, table, geo)
    return _cells_compiled(pts, table, geo, np.empty((len(pts), table.shape[1])))


def path_farthest(z, good, bounds, store, parent, f_lo, f_hi, node) -> np.ndarray:
    """Farthest-first reward per row of ``z`` against a tree path's features and its group's
    earlier rows (see :func:`_path_farthest`)."""
    if not AVAILABLE:
        return path_farthest_numpy(z, good, bounds, store, parent, f_lo, f_hi, node)
    return _farthest_compiled(z, good, bounds, store, parent, f_lo, f_hi, int(node),
                              np.empty(len(z)))


def rollout_returns(per_sample, counts, n_wp, eta_pow, tau):
    """(discounted, undiscounted) return of each rollout (see :func:`_rollout_returns`)."""
    if not AVAILABLE:
        return rollout_returns_numpy(per_sample, counts, n_wp, eta_pow, tau)
    disc = np.empty(len(n_wp))
    undisc = np.empty(len(n_wp))
    _returns_compiled(per_sample, counts, n_wp, eta_pow, int(tau), disc, undisc)
    return disc, undisc


def line_features(ox, oy, wps, spacing, table, geo, with_origin=False) -> np.ndarray:
    """The finite features of the cells of the samples along the polyline (ox, oy) -> ``wps``
    (k, 2), the origin's first when ``with_origin`` (see :func:`_line_features`)."""
    wps = np.ascontiguousarray(wps, dtype=np.float64).reshape(-1, 2)
    if not AVAILABLE:
        pts, _, _ = polyline_samples_numpy(np.array([ox]), np.array([oy]), wps[None],
                                           np.array([len(wps)]), spacing)
        if with_origin:
            pts = np.concatenate([[[ox, oy]], pts])
        z = cell_features_numpy(pts, table, geo)
        return z[np.isfinite(z).all(axis=1)]
    return _line_compiled(float(ox), float(oy), wps, float(spacing), table, geo,
                          bool(with_origin))


def rollout_rewards(ox, oy, wps, n_wp, spacing, table, geo, store, parent, f_lo, f_hi, node,
                    eta_pow, tau):
    """(discounted, undiscounted) return of each rollout (see :func:`_rollout_rewards`)."""
    if not AVAILABLE:
        n = len(n_wp)
        pts, counts, bounds = polyline_samples_numpy(np.full(n, ox), np.full(n, oy), wps, n_wp,
                                                     spacing)
        z = cell_features_numpy(pts, table, geo)
        good = np.isfinite(z).all(axis=1)
        per = path_farthest_numpy(z, good, bounds, store, parent, f_lo, f_hi, node)
        return rollout_returns_numpy(per, counts, n_wp, eta_pow, tau)
    disc = np.empty(len(n_wp))
    undisc = np.empty(len(n_wp))
    _rewards_compiled(float(ox), float(oy), wps, n_wp, float(spacing), table, geo, store,
                      parent, f_lo, f_hi, int(node), eta_pow, int(tau), disc, undisc)
    return disc, undisc


def expansion_drawn(bits, p_aim, n_pool, n_aim, x, y, h, length, mt, pool_sq, pool_xy, alt,
                    heading, first_kid, next_sib, u, min_sib, spacing, table, geo, cand, ends):
    """:func:`expansion_front` with the draws made from ``bits`` (:func:`bits_of`; only where
    :data:`AVAILABLE`)."""
    return _expansion_drawn_compiled(
        bits, float(p_aim), int(n_pool), int(n_aim), float(x), float(y), float(h),
        float(length), float(mt), pool_sq, pool_xy, alt, heading, first_kid, next_sib, int(u),
        float(min_sib), float(spacing), table, geo, cand, ends)


def rollout_drawn(*args) -> None:
    """:func:`rollout_begin` with the draws made from ``bits`` (see :func:`_rollout_drawn`;
    only where :data:`AVAILABLE`)."""
    _rollout_drawn_compiled(*args)


def draws(bits, n_double, n_below, below):
    """``n_double`` doubles then ``n_below`` integers below ``below`` from ``bits`` (only
    where :data:`AVAILABLE`)."""
    return _draws_compiled(bits, int(n_double), int(n_below), int(below))


def np_sum(a) -> float:
    """``a.sum()`` as numpy computes it, compiled (see :func:`_pairwise_sum`)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    return float(_np_sum(a)) if AVAILABLE else float(a.sum())


def score_node(ox, oy, wps, n_wp, spacing, table, geo, store, parent, f_lo, f_hi, v, eta_pow,
               tau, d_v, max_return, depth, first_kid, next_sib, N, Q, R, r, max_q):
    """(discounted, undiscounted returns, best rollout, running max return) of new node ``v``,
    backed up (see :func:`_score_node`)."""
    n = len(n_wp)
    disc, undisc = np.empty(n), np.empty(n)
    args = (float(ox), float(oy), wps, n_wp, float(spacing), table, geo, store, parent, f_lo,
            f_hi, int(v), eta_pow, int(tau), float(d_v), float(max_return), depth, first_kid,
            next_sib, N, Q, R, r, max_q, disc, undisc)
    if not AVAILABLE:
        best, mr = _score_node(*args)
    else:
        best, mr = _score_compiled(*args)
    return disc, undisc, int(best), float(mr)


def leg_reward(z, store, parent, f_lo, f_hi, node) -> float:
    """A new leg's reward after the path of ``node`` (see :func:`_leg_reward`)."""
    z = np.ascontiguousarray(z, dtype=np.float64)
    if not AVAILABLE:
        m = len(z)
        rr = path_farthest_numpy(z, np.ones(m, dtype=bool), np.array([0, m]), store, parent,
                                 f_lo, f_hi, node)
        return float(rr[np.isfinite(rr)].sum())
    return float(_leg_reward_compiled(z, store, parent, f_lo, f_hi, int(node)))
