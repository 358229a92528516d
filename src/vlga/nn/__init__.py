"""Neural building blocks with no driving knowledge: RoPE, RMSNorm, the per-expert MoT layer, pixel
(un)shuffles, Hungarian matching, multi-view deformable sampling and the generic losses (focal, DETR set
loss, rectified flow).

Everything above it (mot, backbones, heads, experts) builds on these; it imports nothing from vlga.
"""
