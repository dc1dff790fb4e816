"""The hand: description (HandSpec), URDF assets, kinematics, surface points and collision."""

from dextog_dist.hand.model import HandModel
from dextog_dist.hand.spec import HandSpec, HandSpecError, load_spec
from dextog_dist.hand.mjcf_to_urdf import HandAssetError

__all__ = ["HandModel", "HandSpec", "HandSpecError", "HandAssetError", "load_spec"]
