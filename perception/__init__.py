"""Keyframe extraction from images of a person doing each subtask (paper Sec. III-A); see the open issue."""
