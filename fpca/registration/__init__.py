"""Registration: landmarks in time, monotone warps through them, and the phase model of a class."""

from fpca.registration.landmarks import LANDMARKS, landmark_frames, progress_signal, via_frame
from fpca.registration.phase import PhaseModel
from fpca.registration.register import landmark_times, register_class, registered_trial
from fpca.registration.warp import Warp

__all__ = ["LANDMARKS", "PhaseModel", "Warp", "landmark_frames", "landmark_times", "progress_signal",
           "register_class", "registered_trial", "via_frame"]
