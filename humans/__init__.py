"""humans: human motion in the workstation (recorded walks, playback, prediction).

Never imports ``hrc``. Filled by the human-motion issue; the package exists now so that the
distribution's three import packages and their dependency direction are fixed from the start.
"""
