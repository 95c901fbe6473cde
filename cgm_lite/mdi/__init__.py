"""Stage 3, the MDI module (paper Eq. 8-16): context windows, the ConvFormer, the dual-Transformer
cross-attention, the advantage decoder, the whole CGM model, and SMART-style encoder pre-training."""
