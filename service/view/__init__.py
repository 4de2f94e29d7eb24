"""What a person sees: Rerun recordings, the live view process, PyBullet playback and figures."""
