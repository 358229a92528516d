"""Converters from other projects' released checkpoints to the weights files vlga's experts load."""
