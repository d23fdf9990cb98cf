"""Serving an agent over a websocket (openpi-style msgpack frames)."""
