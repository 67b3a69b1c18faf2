"""Neural building blocks: encoders, distance heads, the MAD embedding network (no data, no envs)."""
from .madnet import MADNet, build_mad_net
from .encoders import CNNEncoder, InputFeatures, MLPEncoder, default_bins
from .heads import HEADS, LpHead, MaxMeanHead, WideNormHead, make_head, maxmean

__all__ = ["MADNet", "build_mad_net", "CNNEncoder", "InputFeatures", "MLPEncoder", "default_bins", "HEADS", "LpHead", "MaxMeanHead", "WideNormHead", "make_head", "maxmean"]
