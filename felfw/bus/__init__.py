"""Zenoh side of felfw: key layout, payload encodings and the session wrapper."""
