"""Frame encoders: the offline convolutional autoencoder (default) and adapters for pretrained ones."""

from vtwm.encoders.base import FrameDecoder, FrameEncoder
from vtwm.encoders.conv_ae import ConvAEConfig, ConvAutoencoder, train_autoencoder

__all__ = ["ConvAEConfig", "ConvAutoencoder", "FrameDecoder", "FrameEncoder", "train_autoencoder"]
