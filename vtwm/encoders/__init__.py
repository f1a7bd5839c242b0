"""Frame encoders: the offline convolutional autoencoder (default) and adapters for pretrained ones."""

from vtwm.encoders.base import FrameDecoder, FrameEncoder
from vtwm.encoders.conv_ae import ConvAEConfig, ConvAutoencoder, resize_frames, train_autoencoder

__all__ = ["ConvAEConfig", "ConvAutoencoder", "FrameDecoder", "FrameEncoder", "resize_frames", "train_autoencoder"]
