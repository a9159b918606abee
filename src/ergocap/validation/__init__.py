"""Validation against optical motion capture: ISB segment frames, time alignment, error tables."""
