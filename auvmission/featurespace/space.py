"""FeatureSpace: the Mahalanobis geometry of a site's features, its pool, centres and clusters.

The paper measures every feature distance with the Mahalanobis distance

    D_m(z_a, z_b) = sqrt((z_a - z_b) Cov[Z]^-1 (z_a - z_b)^T)

with the covariance estimated over the whole survey area. :class:`FeatureSpace` estimates that
covariance once and builds a whitening matrix ``W`` with ``W W^T = Cov^-1``, so that

    D_m(z_a, z_b) == || (z_a - z_b) W ||

and every distance downstream (reward, metrics, planners) is a plain Euclidean distance between
whitened vectors. It also draws the seeded pool ``Z_space`` (for M_SD), the k-means centres
``Z_K`` (for M_K) and fits the Gaussian mixture whose labels are the clusters of M_C.

Clusters too small to matter. The paper warns that clustering "can lead to suboptimal clusters,
with clusters forming that are either too large or small". A full-covariance mixture fitted to a
pool of 10 000 cells readily spends a component on a handful of outlying cells (a single rock
peak, a spike in the bathymetry): such a component is a cluster no survey can reasonably be asked
to visit, yet it caps M_C below 1 for every path. So every component must hold at least
``min_cluster_fraction`` of the pool (by the labels of the whole pool, which are what M_C counts).
The cells of a smaller component are outliers, not a cluster: they are set aside, the mixture is
refitted (same seed, same number of components) on the rest of the pool and the outliers are
labelled by it, joining the cluster that explains them best; this repeats until every component
is large enough. Should the outliers grow beyond :data:`MAX_OUTLIER_FRACTION` of the pool (no
longer a few stray cells), the refits use one component fewer at a time instead.
``n_clusters_`` reports the components kept, ``n_outliers_`` the cells set aside, and
``dropped_clusters_`` / ``clusters_note_`` say what was set aside or dropped and why.
``min_cluster_fraction = 0`` keeps the mixture as first fitted. On the Duxbury sample the
10-component mixture spent a component on one cell of the 10 000 (the shallowest rock peak,
8.9 m, 37 whitened units from the mean where 99.9 % of the pool lies within 12): M_C was 0.9 for
every plan; with that cell set aside all 10 clusters hold at least 2 % of the pool.

The estimator follows scikit-learn's conventions: the constructor only stores its parameters,
:meth:`FeatureSpace.fit` returns ``self``, learned state ends in ``_`` and all randomness comes
from one ``random_state``.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..core.errors import AuvMissionWarning, FeatureError

#: A band whose standard deviation is below this fraction of max(|mean|, 1) counts as constant.
CONSTANT_REL_STD = 1e-9
#: Eigenvalues of the correlation matrix below this fraction of the largest are raised to it.
#: Float32 features of perfectly collinear bands leave residual eigenvalues near 1e-14; real,
#: merely correlated bands stay far above 1e-9.
EIGEN_REL_FLOOR = 1e-9
#: k-means restarts (fixed, so results do not depend on the scikit-learn version's default).
KMEANS_N_INIT = 10
#: Default least share of the pool a mixture component must hold (0.5 %: 50 cells of 10 000).
MIN_CLUSTER_FRACTION = 0.005
#: At most this share of the pool is set aside as outlying cells; beyond it (or after
#: MAX_OUTLIER_REFITS refits that set cells aside) the mixture gets fewer components instead.
MAX_OUTLIER_FRACTION = 0.02
MAX_OUTLIER_REFITS = 5
#: Rows per chunk when labelling a raster.
LABEL_CHUNK = 262_144


class DegenerateFeatureWarning(AuvMissionWarning):
    """The feature covariance was singular (a constant band, a flat site, collinear bands)."""


class FeatureSpace:
    """Whitening, sample pool, k-means centres and Gaussian-mixture clusters of a site's features.

    Parameters
    ----------
    n_pool : int
        Size of the seeded pool ``Z_space`` of valid cells (all of them when fewer are valid).
    n_centres : int
        K, the number of k-means centres ``Z_K`` used by M_K.
    n_clusters : int
        Components of the Gaussian mixture whose labels define the clusters of M_C (asked for;
        fewer are kept when some would be smaller than ``min_cluster_fraction``).
    max_fit_samples : int
        Mean and covariance use every valid cell, or a seeded sample of this many.
    random_state : int | None
        Seed of every random choice (fit sample, pool, k-means, mixture).
    min_cluster_fraction : float
        Least share of the pool a mixture component must hold (by hard labels); the cells of a
        smaller one are set aside as outliers and the mixture refitted without them (with fewer
        components when the outliers grow beyond :data:`MAX_OUTLIER_FRACTION` of the pool), until
        every component is large enough. 0 keeps the mixture as first fitted.

    Learned attributes
    ------------------
    mean_ (d,), cov_ (d, d) (the covariance whose inverse defines the distance: the sample
    covariance, regularised when it was singular), precision_ (d, d) = inverse of ``cov_``,
    whitener_ (d, d), pool_ (N, d) raw, pool_w_ (N, d) whitened, pool_xy_ (N, 2) cell centres or
    None (array input), centres_ (K, d) raw, centres_w_ (K, d) whitened, kmeans_, gmm_
    (the scikit-learn estimators, not pickled), mixture_ (the mixture's weights, means and
    Cholesky factors of the precisions, which :meth:`labels_w` uses), pool_labels_ (N,), n_features_, feature_names_, n_fit_samples_, degenerate_bands_ (names of
    the bands that needed regularising; empty when none), n_clusters_ (components kept),
    n_outliers_ (pool cells set aside from the mixture's fit), dropped_clusters_ (one dict per
    refit: ``n_components`` fitted, ``n_cells`` and ``shares`` of the pool of the components that
    were too small, the ``action`` taken; empty when none was), clusters_note_ (one sentence on
    what was set aside or dropped and why; "" when nothing was).
    """

    def __init__(self, n_pool=10_000, n_centres=10, n_clusters=10, max_fit_samples=200_000,
                 random_state=0, min_cluster_fraction=MIN_CLUSTER_FRACTION):
        self.n_pool = n_pool
        self.n_centres = n_centres
        self.n_clusters = n_clusters
        self.max_fit_samples = max_fit_samples
        self.random_state = random_state
        self.min_cluster_fraction = min_cluster_fraction

    # ------------------------------------------------------------------ fitting
    def fit(self, features) -> "FeatureSpace":
        """Learn the space from a :class:`~auvmission.terrain.features.FeatureRaster` or an (n, d) array.

        Rows (cells) with any non-finite feature are ignored.
        """
        for name in ("n_pool", "n_centres", "n_clusters", "max_fit_samples"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise FeatureError(f"FeatureSpace {name} must be a positive integer, not {value!r}")
        frac = self.min_cluster_fraction
        if not isinstance(frac, (int, float, np.integer, np.floating)) or not 0.0 <= frac < 1.0:
            raise FeatureError(
                f"FeatureSpace min_cluster_fraction must be a number in [0, 1), not {frac!r}")
        seeds = np.random.SeedSequence(self.random_state).spawn(4)
        fit_rng, pool_rng = (np.random.default_rng(s) for s in seeds[:2])
        km_seed, gmm_seed = (int(s.generate_state(1)[0] >> 1) for s in seeds[2:])

        if hasattr(features, "valid_cells") and hasattr(features, "data"):
            names = list(features.names)
            x_fit = features.valid_values(self.max_fit_samples, fit_rng)
            pool, pool_xy = features.valid_cells(self.n_pool, pool_rng)
        else:
            arr = np.asarray(features, dtype=np.float64)
            if arr.ndim != 2:
                raise FeatureError(f"features must be an (n, d) array, not shape {arr.shape}")
            arr = arr[np.isfinite(arr).all(axis=1)]
            names = [f"feature_{i}" for i in range(arr.shape[1])]
            x_fit = _subsample(arr, self.max_fit_samples, fit_rng)
            pool, pool_xy = _subsample(arr, self.n_pool, pool_rng), None
        if x_fit.shape[0] < 2:
            raise FeatureError(
                f"only {x_fit.shape[0]} cell(s) have features; a feature space needs at least 2 "
                "valid cells (check the bathymetry's valid area)"
            )
        self.feature_names_ = names
        self.n_features_ = int(x_fit.shape[1])
        self.n_fit_samples_ = int(x_fit.shape[0])
        self._fit_metric(x_fit)

        self.pool_ = pool
        self.pool_xy_ = pool_xy
        self.pool_w_ = self.transform(pool)
        # The pool is small (10^4 x d): one thread is fast, and avoids OpenMP/BLAS threads
        # spinning against each other on a busy machine (measured 0.5 s vs 18 s for k-means on
        # 2 loaded cores). Results do not depend on the thread count.
        with _one_thread():
            self._fit_centres(km_seed)
            self._fit_clusters(gmm_seed)
        return self

    def _fit_metric(self, x):
        mean = x.mean(axis=0)
        cov = np.atleast_2d(np.cov(x, rowvar=False))
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        constant = std <= CONSTANT_REL_STD * np.maximum(np.abs(mean), 1.0)
        # Standardise so the eigenvalue floor does not depend on the bands' units. A constant band
        # gets unit scale and no correlation: it cannot separate cells of this site anyway.
        scale = np.where(constant, 1.0, std)
        corr = cov / np.outer(scale, scale)
        corr[constant, :] = 0.0
        corr[:, constant] = 0.0
        corr[constant, constant] = 1.0
        corr = 0.5 * (corr + corr.T)
        evals, evecs = np.linalg.eigh(corr)
        floor = EIGEN_REL_FLOOR * max(float(evals.max()), 1.0)
        small = evals < floor
        bad = set(np.flatnonzero(constant).tolist())
        for k in np.flatnonzero(small):
            loading = np.abs(evecs[:, k])
            bad.update(np.flatnonzero(loading >= 0.1 * loading.max()).tolist())
        evals = np.maximum(evals, floor)
        self.mean_ = mean
        self.whitener_ = (evecs / np.sqrt(evals)[None, :]) / scale[:, None]
        self._unwhitener = (evecs * np.sqrt(evals)[None, :]).T * scale[None, :]
        degenerate = bool(constant.any() or small.any())
        if degenerate:
            self.cov_ = self._unwhitener.T @ self._unwhitener
        else:
            self.cov_ = cov
        self.precision_ = self.whitener_ @ self.whitener_.T
        self.degenerate_bands_ = [self.feature_names_[i] for i in sorted(bad)]
        #: every band constant (a flat site): one warning says so, not one per fitted part
        self._flat = bool(constant.all())
        if self._flat:
            warnings.warn(
                "every feature is constant over the site (constant: "
                f"{', '.join(self.feature_names_)}): a flat raster? Its pool holds only 1 "
                "distinct feature vector, so one k-means centre and one mixture component "
                "describe it and every plan scores alike",
                DegenerateFeatureWarning,
                stacklevel=3,
            )
        elif degenerate:
            parts = []
            if constant.any():
                parts.append("constant: " + ", ".join(
                    self.feature_names_[i] for i in np.flatnonzero(constant)))
            collinear = sorted(bad - set(np.flatnonzero(constant).tolist()))
            if collinear:
                parts.append("collinear: " + ", ".join(self.feature_names_[i] for i in collinear))
            warnings.warn(
                f"feature covariance is singular ({'; '.join(parts)}); regularised with an "
                f"eigenvalue floor of {EIGEN_REL_FLOOR:g} of the largest (on the correlation "
                "scale): distances stay finite; consider dropping the band(s)",
                DegenerateFeatureWarning,
                stacklevel=3,
            )

    def _distinct(self, n_wanted, what):
        """How many clusters the pool can support (its number of distinct rows)."""
        n_distinct = int(np.unique(self.pool_w_, axis=0).shape[0])
        if n_distinct < n_wanted and not getattr(self, "_flat", False):
            warnings.warn(
                f"the pool holds only {n_distinct} distinct feature vector(s); using {n_distinct} "
                f"{what} instead of {n_wanted}",
                DegenerateFeatureWarning,
                stacklevel=4,
            )
        return max(1, min(n_wanted, n_distinct))

    def _fit_centres(self, seed):
        from sklearn.cluster import KMeans

        k = self._distinct(self.n_centres, "k-means centres")
        self.kmeans_ = KMeans(n_clusters=k, n_init=KMEANS_N_INIT, random_state=seed)
        self.kmeans_.fit(self.pool_w_)
        self.centres_w_ = np.asarray(self.kmeans_.cluster_centers_, dtype=np.float64)
        self.centres_ = self.inverse_transform(self.centres_w_)

    def _fit_clusters(self, seed):
        """Fit the mixture; see "Clusters too small to matter" in the module docstring.

        Each round fits ``k`` components (same seed) to the pool less the cells set aside so far
        and labels the WHOLE pool (M_C counts those labels). The cells of each component holding
        fewer than ``min_cluster_fraction`` of the pool are set aside as outliers, smallest
        component first, as long as the outliers stay within :data:`MAX_OUTLIER_FRACTION` of the
        pool (a few stray cells) and :data:`MAX_OUTLIER_REFITS` refits; the mixture is then
        refitted with the same ``k`` and the outliers are labelled by it (they join the component
        that explains them best). A small component that cannot be set aside (too large, or
        holding only cells set aside already) makes the next fit one component fewer. The loop
        ends when every component is large enough (or one is left): every round sets cells aside
        or lowers ``k``.
        """
        from sklearn.mixture import GaussianMixture

        k0 = k = self._distinct(self.n_clusters, "mixture components")
        x = self.pool_w_
        n = x.shape[0]
        min_cells = float(self.min_cluster_fraction) * n
        max_out = MAX_OUTLIER_FRACTION * n
        fit_on = np.ones(n, dtype=bool)
        self.dropped_clusters_ = []
        refits = 0
        while True:
            gmm = GaussianMixture(n_components=k, covariance_type="full", n_init=1,
                                  max_iter=200, reg_covar=1e-6, random_state=seed)
            gmm.fit(x[fit_on] if fit_on.sum() >= k else x)
            labels = gmm.predict(x).astype(np.int64)
            counts = np.bincount(labels, minlength=k)
            small = np.flatnonzero(counts < min_cells)
            if small.size == 0 or k == 1:
                break
            refits += 1
            aside, fewer = 0, False
            for j in small[np.argsort(counts[small], kind="stable")]:
                cells = (labels == j) & fit_on
                m = int(cells.sum())
                if (m == 0 or refits > MAX_OUTLIER_REFITS
                        or int((~fit_on).sum()) + m > max_out):
                    fewer = True
                else:
                    fit_on &= ~cells
                    aside += m
            actions = []
            if aside:
                actions.append(f"{aside} cell(s) set aside as outliers")
            if fewer:
                actions.append("one component fewer")
                k -= 1
            self.dropped_clusters_.append({
                "n_components": int(k + fewer),
                "n_cells": [int(c) for c in counts[small]],
                "shares": [float(c) / n for c in counts[small]],
                "action": "; ".join(actions),
            })
        self.gmm_ = gmm
        self.mixture_ = {"weights": np.asarray(gmm.weights_, dtype=np.float64),
                         "means": np.asarray(gmm.means_, dtype=np.float64),
                         "precisions_cholesky": np.asarray(gmm.precisions_cholesky_,
                                                           dtype=np.float64)}
        self.pool_labels_ = labels
        self.n_outliers_ = int((~fit_on).sum())
        parts = []
        if self.n_outliers_:
            parts.append(
                f"{self.n_outliers_} outlying pool cell(s) formed mixture components holding "
                f"less than {self.min_cluster_fraction:.2%} of the {n}-cell pool, which no "
                "survey can reasonably be asked to visit: the mixture was refitted without them "
                "and they belong to the cluster that explains them best")
        if k < k0:
            parts.append(f"kept {k} of {k0} mixture clusters: the others held less than "
                         f"{self.min_cluster_fraction:.2%} of the pool")
        self.clusters_note_ = "; ".join(parts) + (" (min_cluster_fraction sets the limit)"
                                                  if parts else "")

    def centres_for(self, k: int, seed: int) -> np.ndarray:
        """Whitened centres (k, d) of another k-means (``k`` centres, ``seed``) on this space's
        pool, for M_K at another K; the fitted ``centres_w_`` when ``k`` is the space's own."""
        from sklearn.cluster import KMeans

        if not hasattr(self, "pool_w_"):
            raise FeatureError("this FeatureSpace is not fitted yet; call fit(features) first")
        if int(k) == len(self.centres_w_):
            return self.centres_w_
        k = self._distinct(int(k), "k-means centres")
        with _one_thread():
            km = KMeans(n_clusters=k, n_init=KMEANS_N_INIT, random_state=int(seed)).fit(self.pool_w_)
        return np.asarray(km.cluster_centers_, dtype=np.float64)

    # ------------------------------------------------------------------ using the space
    def _check(self, z):
        if not hasattr(self, "whitener_"):
            raise FeatureError("this FeatureSpace is not fitted yet; call fit(features) first")
        z = np.asarray(z, dtype=np.float64)
        one = z.ndim == 1
        z = np.atleast_2d(z)
        if z.ndim != 2 or z.shape[1] != self.n_features_:
            raise FeatureError(
                f"features have {z.shape[-1]} band(s) but the space was fitted on "
                f"{self.n_features_} ({', '.join(self.feature_names_)})"
            )
        return z, one

    @property
    def n_clusters_(self) -> int:
        """Number of mixture components kept (the M_C denominator): ``n_clusters`` asked for,
        fewer when the pool holds fewer distinct rows or components smaller than
        ``min_cluster_fraction`` were dropped (see ``clusters_note_``)."""
        return int(len(self.mixture_["weights"]))

    def labels_w(self, z_w) -> np.ndarray:
        """Mixture cluster label of each whitened feature row (n, d): the most probable
        component, computed from the fitted mixture's weights, means and Cholesky factors of the
        precisions as scikit-learn's ``GaussianMixture.predict`` computes it (full covariances),
        operation for operation, so the labels are its labels; scikit-learn is needed to fit the
        mixture, not to use it (a space read from the site cache does not import it)."""
        x = np.asarray(z_w, dtype=np.float64)
        mix = self.mixture_
        means, chol = mix["means"], mix["precisions_cholesky"]
        k, d = means.shape
        log_det = np.sum(np.log(chol.reshape(k, -1)[:, :: d + 1]), 1)
        log_prob = np.empty((x.shape[0], k))
        for j, (mu, pc) in enumerate(zip(means, chol)):
            y = np.dot(x, pc) - np.dot(mu, pc)
            log_prob[:, j] = np.sum(np.square(y), axis=1)
        weighted = -0.5 * (d * np.log(2 * np.pi) + log_prob) + log_det + np.log(mix["weights"])
        return weighted.argmax(axis=1)

    def __getstate__(self):
        """Pickled without the scikit-learn estimators (their arrays are kept), so that reading
        a space back needs numpy only."""
        state = dict(self.__dict__)
        state.pop("gmm_", None)
        state.pop("kmeans_", None)
        return state

    def transform(self, z) -> np.ndarray:
        """Whitened features: ``mahalanobis(a, b, precision_) == norm(transform(a) - transform(b))``.

        Accepts (d,) or (n, d); NaN rows stay NaN.
        """
        z, one = self._check(z)
        out = (z - self.mean_) @ self.whitener_
        return out[0] if one else out

    def inverse_transform(self, z_w) -> np.ndarray:
        """Raw features from whitened ones."""
        z_w = np.asarray(z_w, dtype=np.float64)
        return z_w @ self._unwhitener + self.mean_

    def mahalanobis(self, a, b) -> np.ndarray:
        """Mahalanobis distance between rows of ``a`` and ``b`` (broadcast)."""
        return np.linalg.norm(self.transform(a) - self.transform(b), axis=-1)

    def labels(self, z) -> np.ndarray:
        """Mixture cluster label of each (raw) feature row; -1 for rows with a non-finite value."""
        z, one = self._check(z)
        out = np.full(z.shape[0], -1, dtype=np.int64)
        ok = np.isfinite(z).all(axis=1)
        idx = np.flatnonzero(ok)
        for s in range(0, idx.size, LABEL_CHUNK):
            sel = idx[s:s + LABEL_CHUNK]
            out[sel] = self.labels_w(self.transform(z[sel]))
        return out[0] if one else out

    def cluster_raster(self, features) -> np.ndarray:
        """int16 (rows, cols) raster of mixture labels for a FeatureRaster; -1 where invalid."""
        data = np.asarray(features.data)
        if data.shape[0] != self.n_features_:
            raise FeatureError(
                f"feature raster has {data.shape[0]} band(s) but the space was fitted on "
                f"{self.n_features_}"
            )
        rows, cols = data.shape[1:]
        flat = data.reshape(data.shape[0], -1)
        out = np.full(rows * cols, -1, dtype=np.int16)
        idx = np.flatnonzero(np.asarray(features.valid).ravel())
        with _one_thread(fitting=False):
            for s in range(0, idx.size, LABEL_CHUNK):
                sel = idx[s:s + LABEL_CHUNK]
                z = flat[:, sel].T.astype(np.float64)
                out[sel] = self.labels_w(self.transform(z)).astype(np.int16)
        return out.reshape(rows, cols)


def _one_thread(fitting: bool = True):
    # Load the libraries first: threadpoolctl only limits thread pools already loaded (numpy's
    # BLAS is loaded already; scikit-learn's only where it fits).
    from threadpoolctl import threadpool_limits

    if fitting:
        import scipy.linalg  # noqa: F401
        import sklearn.cluster  # noqa: F401
        import sklearn.mixture  # noqa: F401

    return threadpool_limits(limits=1)


def _subsample(arr, n, rng):
    if arr.shape[0] <= n:
        return arr.copy()
    idx = np.sort(rng.choice(arr.shape[0], size=n, replace=False))
    return arr[idx]
