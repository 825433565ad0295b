"""Keyframe-guided whole-body trajectory optimization for the G1 (paper Sec. IV); see the open issue."""
