"""MAVLink mission upload and download (pymavlink), and the read-back comparison.

``urls`` checks the ``--connect`` URL before anything is opened; ``protocol.Link`` speaks the
mission protocol; ``items`` reads a file's items and writes what a vehicle holds; ``compare``
checks one against the other, knowing what ArduSub changes.
"""
