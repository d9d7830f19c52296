"""The light transport 3D embedding model (LTE): grouping stages, a PTv3 U-Net encoder and a local query
decoder, in plain PyTorch. See `model` for the pipeline and `config` for the presets."""

from gi_bench.baselines.lte.config import PRESETS, LTEConfig
from gi_bench.baselines.lte.model import MODEL_NAME, EncodedScene, LightTransportEmbedding

__all__ = ["MODEL_NAME", "PRESETS", "EncodedScene", "LTEConfig", "LightTransportEmbedding"]
