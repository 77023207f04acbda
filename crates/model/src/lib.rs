//! MOT-DETR in Burn.
