"""Design: LQR state feedback and the sliding mode observer (LMIs, gains)."""
