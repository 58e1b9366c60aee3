"""Building blocks: steerable convs (``equivariant``, the only e2cnn user), rotations and
the lift R_n (``rotate``), the equivariant U-Net (``unet``), FFT correlation (``correlation``),
the Transporter's hourglass ResNet (``resnet``), and the baselines' plain parts: an MLP
(``mlp``), a mixture density head (``mdn``) and the spatial soft-argmax (``spatial_softmax``).

Submodules are imported explicitly (``from etn.nn.unet import EquivariantUNet``) so that
importing ``etn.nn`` stays cheap for code that needs only part of it.
"""
