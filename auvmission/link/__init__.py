"""MAVLink mission upload and download (pymavlink), and the read-back comparison.

``protocol.Link`` speaks the mission protocol; ``items`` reads a file's items and writes what a
vehicle holds; ``compare`` checks one against the other, knowing what ArduSub changes.
"""
