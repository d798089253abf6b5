"""Events: the stream type, event-Gaussian association (eqs. 3-4), spatial modulation (eqs. 5-7) and
the event alignment loss L_LI (eq. 12)."""

from motiongs.events.associate import EventGrid, MotionStats, associate
from motiongs.events.loss import event_frames, event_loss, exposure_frames
from motiongs.events.modulation import (
                                       blur_covariance_addend,
                                       blur_streak,
                                       bounded_addend,
                                       motion_axis,
                                       shape_loss,
                                       spatial_prior,
)
from motiongs.events.stream import EventStream

__all__ = ["EventGrid", "EventStream", "MotionStats", "associate", "blur_covariance_addend", "blur_streak",
           "bounded_addend", "event_frames", "event_loss", "exposure_frames", "motion_axis", "shape_loss",
           "spatial_prior"]
