"""Golden vectors from UniDriveVLA's own code for vlga's equivalence tests (run by hand, never in CI).

It checks out a UniDriveVLA snapshot into a temporary directory, imports its nuScenes modules (the planning
head, the unified perception decoder, the Sparse4D blocks, its Qwen3-VL modeling file) with mmcv / mmdet
reduced to registries and a few layer aliases, builds ``QwenVL3APlanningHead`` through its own constructor at
tiny sizes, gives every parameter random values, and runs its inference path (``forward_test``) and its
planning loss on random inputs. Everything runs in float32 on the CPU, under transformers 4.57.1 with
UniDriveVLA's replacement ``modeling_qwen3_vl.py`` (its documented install).

Replaced, because they are compiled or CUDA-only (each with the same arithmetic, in plain PyTorch):
  * ``deformable_aggregation_ext`` (Sparse4D's CUDA op): a transliteration of its kernel (bilinear sampling
    at ``loc * size - 0.5`` with zero outside the map, points outside the open unit square dropped);
  * flash-attn inside ``MultiheadFlashAttention``: softmax(q kᵀ / √d) v;
  * the image processor and prompt tokenizer: ``embed_prefix`` / ``_build_driving_batch`` return given
    prefix embeddings, ids, DeepStack features and raw vision features (U's own embedding is covered by
    vlga's Qwen3-VL equivalence tests), so the vision tower itself does not run here.
Not reproduced: temporal instance banks (the first frame of a sequence is what runs: no cached instances),
the OccWorld VAE decoder (built, not run), training-time masks (vlga uses the inference mask throughout).

With --layouts it also builds the released 2B and 8B heads from their stage-2 configs on the meta device and
writes their key -> shape layouts, which check vlga_base.yaml / vlga_large.yaml against the real key sets.

Usage (a venv with torch, transformers==4.57.1's dependencies, peft, timm; no torchvision needed):
    python tests/upstream/unidrivevla/generate_goldens.py --layouts \
        --mirror /work/.mirror/xiaomi-research+unidrivevla/repo --out tests/upstream/unidrivevla/data
"""

from __future__ import annotations

import argparse
import gzip
import importlib.machinery
import importlib.util
import json
import subprocess
import sys
import tempfile
import types
from pathlib import Path

import numpy as np
import torch
from torch import nn

NUSCENES = "nuScenes/projects/mmdet3d_plugin"

# Tiny sizes. head_dim stays 128: UniDriveVLA's perception expert takes the text config's default head_dim,
# so any other value breaks its K/V cache hand-over from the VLM (the same holds at 2B and 8B).
B, VIEWS, GRID, VIS_DIM = 2, 6, (4, 6), 24
U = dict(hidden=64, ffn=128, heads=2, kv=1, layers=3)
EXPERT = dict(hidden=32, ffn=64, heads=2, kv=1)
EMBED, GROUPS, NUM_DET, NUM_MAP, NUM_SAMPLE, NUM_CLS, NUM_MAP_CLS = 16, 2, 12, 4, 4, 10, 3
# vlga's demo tokenizer without its six view tokens, and its special-token ids: the converted U reads that
# tokenizer, which then holds the view tokens at the ids UniDriveVLA's resized embedding gives them.
FUT_TS, FUT_MODE, VOCAB = 12, 6, 1018
TOKEN_IDS = dict(image_token_id=12, video_token_id=13, vision_start_token_id=9, vision_end_token_id=10)
IMAGE_WH = (96.0, 64.0)
LORA = dict(r=4, lora_alpha=8, target_modules=["q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj",
                                                "down_proj"], lora_dropout=0.0, bias="none")


# --- checkout ---------------------------------------------------------------------------------------------
def checkout(mirror: Path, dest: Path) -> str:
    commit = subprocess.check_output(["git", "--git-dir", str(mirror), "rev-parse", "HEAD"], text=True).strip()
    paths = ["nuScenes/projects", "qwenvl3/transformers_replace"]
    archive = subprocess.Popen(["git", "--git-dir", str(mirror), "archive", commit, *paths], stdout=subprocess.PIPE)
    subprocess.check_call(["tar", "-x", "-C", str(dest)], stdin=archive.stdout)
    if archive.wait():
        raise SystemExit("git archive failed")
    return commit


# --- mmcv / mmdet reduced to what these modules use -------------------------------------------------------
class Registry(dict):
    def register_module(self, name=None, force=False, module=None):
        def put(cls):
            self[name or cls.__name__] = cls
            return cls
        return put(module) if module is not None else put


REGISTRIES: dict[str, Registry] = {}


def registry(name: str) -> Registry:
    return REGISTRIES.setdefault(name, Registry())


def build_from_cfg(cfg, reg, default_args=None):
    args = dict(cfg)
    args.update(default_args or {})
    kind = args.pop("type")
    return (reg[kind] if isinstance(kind, str) else kind)(**args)


class BaseModule(nn.Module):
    def __init__(self, init_cfg=None):
        super().__init__()


class Sequential(nn.Sequential):
    def __init__(self, *args, init_cfg=None):
        super().__init__(*args)


class _Placeholder:
    """Names imported at module level but never used on the paths run here."""

    def __init__(self, *args, **kwargs):
        raise RuntimeError(f"{type(self).__name__} is not available in the golden generator")


def module(name: str, **attrs) -> types.ModuleType:
    mod = sys.modules.get(name) or types.ModuleType(name)
    mod.__spec__ = importlib.machinery.ModuleSpec(name, None, is_package=True)
    for key, value in attrs.items():
        setattr(mod, key, value)

    def missing(attr):
        if attr.isupper():
            return registry(attr)
        if attr.startswith("__"):
            raise AttributeError(attr)
        return type(attr, (_Placeholder,), {})

    mod.__getattr__ = missing
    sys.modules[name] = mod
    return mod


def package(name: str, path: Path | None = None) -> types.ModuleType:
    """A package shell: its submodules import from ``path`` while its own __init__ never runs."""
    mod = module(name)
    mod.__path__ = [str(path)] if path else []
    return mod


def load_file_as(name: str, path: Path) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def identity_decorator(*args, **kwargs):
    return lambda fn: fn


def build_norm_layer(cfg, num_features, postfix=""):
    cfg = dict(cfg)
    kind = cfg.pop("type")
    if kind != "LN":
        raise NotImplementedError(kind)
    return f"ln{postfix}", nn.LayerNorm(num_features, eps=cfg.pop("eps", 1e-5), **cfg)


def build_activation_layer(cfg):
    cfg = dict(cfg)
    return {"ReLU": nn.ReLU, "GELU": nn.GELU, "SiLU": nn.SiLU}[cfg.pop("type")](**cfg)


def build_dropout(cfg):
    cfg = dict(cfg)
    if cfg.pop("type") != "Dropout":
        raise NotImplementedError(cfg)
    return nn.Dropout(cfg.get("drop_prob", 0.0))


def deformable_aggregation_forward(mc_ms_feat, spatial_shape, scale_start_index, sampling_location, weights):
    """Sparse4D's CUDA kernel, element for element: (bs, F, C) features, (cams, levels, 2) shapes,
    (cams, levels) starts, (bs, A, P, cams, 2) locations in [0, 1], (bs, A, P, cams, levels, groups) weights."""
    bs, _, channels = mc_ms_feat.shape
    _, anchors, points, cams, levels, groups = weights.shape
    out = mc_ms_feat.new_zeros(bs, anchors, channels)
    group_of_channel = torch.arange(channels) // (channels // groups)
    for cam in range(cams):
        loc = sampling_location[:, :, :, cam]  # (bs, A, P, 2): x, y
        inside = (loc[..., 0] > 0) & (loc[..., 0] < 1) & (loc[..., 1] > 0) & (loc[..., 1] < 1)
        for level in range(levels):
            h, w = (int(v) for v in spatial_shape[cam, level])
            start = int(scale_start_index[cam, level])
            feat = mc_ms_feat[:, start:start + h * w]  # (bs, h*w, C), row-major
            h_im, w_im = loc[..., 1] * h - 0.5, loc[..., 0] * w - 0.5
            h_low, w_low = torch.floor(h_im).long(), torch.floor(w_im).long()
            lh, lw = h_im - h_low, w_im - w_low
            value = torch.zeros(bs, anchors, points, channels)
            for dh, dw, wt in ((0, 0, (1 - lh) * (1 - lw)), (0, 1, (1 - lh) * lw), (1, 0, lh * (1 - lw)),
                               (1, 1, lh * lw)):
                hh, ww = h_low + dh, w_low + dw
                ok = (hh >= 0) & (hh <= h - 1) & (ww >= 0) & (ww <= w - 1)
                index = (hh.clamp(0, h - 1) * w + ww.clamp(0, w - 1)).reshape(bs, -1)
                corner = torch.gather(feat, 1, index[..., None].expand(-1, -1, channels))
                corner = corner.reshape(bs, anchors, points, channels)
                value = value + (wt * ok)[..., None] * corner
            weight = weights[:, :, :, cam, level][..., group_of_channel]  # (bs, A, P, C)
            out = out + (inside[..., None] * value * weight).sum(2)
    return out


def flash_attention_fp32(self, q, kv, causal=False, key_padding_mask=None):
    """flash-attn's varlen kernel as plain attention: q (B, T, H, D), kv (B, S, 2, H, D)."""
    assert not causal and key_padding_mask is None
    k, v = kv.unbind(2)
    scale = self.softmax_scale or q.shape[-1] ** -0.5
    att = torch.einsum("bthd,bshd->bhts", q, k).mul(scale).softmax(-1)
    return torch.einsum("bhts,bshd->bthd", att, v), None


def install_stubs(root: Path) -> None:
    sys.path.insert(0, str(root / "nuScenes"))
    # UniDriveVLA's install: transformers 4.57.1 with its qwen3_vl modeling file replaced by theirs.
    import transformers
    import transformers.models.qwen3_vl.configuration_qwen3_vl
    if transformers.__version__ != "4.57.1":
        raise SystemExit(f"needs transformers 4.57.1 (UniDriveVLA's pin), found {transformers.__version__}")
    load_file_as("transformers.models.qwen3_vl.modeling_qwen3_vl",
                 root / "qwenvl3/transformers_replace/models/qwen3_vl/modeling_qwen3_vl.py")
    norm = registry("NORM_LAYERS")
    norm["LN"] = nn.LayerNorm
    module("mmcv")
    module("mmcv.cnn", Linear=nn.Linear, Scale=MmcvScale, build_activation_layer=build_activation_layer,
           build_norm_layer=build_norm_layer, xavier_init=lambda *a, **k: None, constant_init=lambda *a, **k: None,
           bias_init_with_prob=lambda p: float(-np.log((1 - p) / p)))
    module("mmcv.cnn.bricks")
    module("mmcv.cnn.bricks.registry")
    module("mmcv.cnn.bricks.transformer")
    module("mmcv.cnn.bricks.drop", build_dropout=build_dropout)
    module("mmcv.utils", build_from_cfg=build_from_cfg, deprecated_api_warning=identity_decorator, Registry=Registry)
    module("mmcv.runner", BaseModule=BaseModule, auto_fp16=identity_decorator, force_fp32=identity_decorator,
           Hook=object)
    module("mmcv.runner.base_module", BaseModule=BaseModule, Sequential=Sequential)
    module("mmdet")
    build = lambda name: (lambda cfg, *a, **k: build_from_cfg(cfg, registry(name)))  # noqa: E731
    module("mmdet.models", build_head=build("HEADS"), build_loss=build("LOSSES"))
    module("mmdet.models.builder", build_head=build("HEADS"), build_loss=build("LOSSES"))
    module("mmdet.models.losses")
    module("mmdet.models.detectors")
    module("mmdet.models.detectors.base", BaseDetector=nn.Module)
    module("mmdet.core", reduce_mean=lambda x: x)
    for name in ("mmdet.core.bbox", "mmdet.core.bbox.builder", "mmdet.core.bbox.match_costs",
                 "mmdet.core.bbox.match_costs.builder", "mmdet.core.bbox.assigners"):
        module(name)
    module("mmdet.core.bbox.assigners", BaseAssigner=object, AssignResult=object)
    module("deepspeed")
    module("qwen_vl_utils")
    module("flash_attn")
    module("flash_attn.flash_attn_interface")
    module("flash_attn.bert_padding")
    timm_layers = Path(importlib.util.find_spec("timm").origin).parent / "layers"
    package("timm", timm_layers.parent)
    package("timm.layers", timm_layers)
    mlp = load_file_as("timm.layers.mlp", timm_layers / "mlp.py")
    module("timm.models")
    module("timm.models.layers", Mlp=mlp.Mlp)
    plugin = root / NUSCENES
    package("projects", root / "nuScenes/projects")
    package("projects.mmdet3d_plugin", plugin)
    for sub in ("models", "models/detection3d", "models/map", "models/ego", "models/motion", "losses", "core",
                "unidrivevla", "unidrivevla/dense_heads", "unidrivevla/vae"):
        package("projects.mmdet3d_plugin." + sub.replace("/", "."), plugin / sub)
    module("projects.mmdet3d_plugin.ops.deformable_aggregation_ext",
           deformable_aggregation_forward=deformable_aggregation_forward)


class MmcvScale(nn.Module):
    """mmcv.cnn.bricks.scale.Scale: a learnable factor, ``nn.Parameter(torch.tensor(scale))``, times x."""

    def __init__(self, scale=1.0):
        super().__init__()
        self.scale = nn.Parameter(torch.tensor(scale, dtype=torch.float))

    def forward(self, x):
        return x * self.scale


def import_unidrivevla():
    names = ["models.blocks", "models.attention", "models.instance_bank", "models.separate_attn",
             "models.detection3d.detection3d_blocks", "models.map.map_blocks", "models.ego.instance_bank",
             "models.ego.blocks", "models.motion.blocks", "losses.flow_planning_loss", "unidrivevla.vae.vae_2d_resnet",
             "unidrivevla.dense_heads.unidrivevla_vlm_qwenvl3", "unidrivevla.dense_heads.qwenvl3_vla_planning_head"]
    mods = {n: importlib.import_module("projects.mmdet3d_plugin." + n) for n in names}
    mods["models.attention"].FlashAttention.forward = flash_attention_fp32
    return mods


# --- the tiny planning head, built by its own constructor --------------------------------------------------
class StubTokenizer:
    pad_token_id = 0

    def __init__(self):
        self.vocab = {f"t{i}": i for i in range(VOCAB)}

    def get_vocab(self):
        return dict(self.vocab)

    def add_tokens(self, tokens):
        for t in tokens:
            self.vocab.setdefault(t, len(self.vocab))

    def __len__(self):
        return len(self.vocab)

    def convert_tokens_to_ids(self, token):
        return self.vocab[token]


def build_head(mods, tmp: Path):
    head_mod = mods["unidrivevla.dense_heads.qwenvl3_vla_planning_head"]
    vlm_mod = mods["unidrivevla.dense_heads.unidrivevla_vlm_qwenvl3"]
    real_vlm_cls = vlm_mod.Qwen3VLForConditionalGeneration

    def tiny_vlm(config):
        # Their constructor hard-codes the 2B vision tower; only its sizes shrink here.
        v = config.vision_config
        v.depth, v.hidden_size, v.intermediate_size, v.num_heads = 4, VIS_DIM, 2 * VIS_DIM, 2
        v.out_hidden_size, v.deepstack_visual_indexes, v.num_position_embeddings = U["hidden"], [0, 1, 2], 64
        config.text_config.vocab_size = VOCAB
        for key, value in TOKEN_IDS.items():
            setattr(config, key, value)
        return real_vlm_cls(config=config)

    def tiny_config(variant: str):
        cfg = U if variant.startswith("qwen3_vl") else EXPERT
        return head_mod.QwenConfig(head_dim=128, hidden_size=cfg["hidden"], intermediate_size=cfg["ffn"],
                                   num_attention_heads=cfg["heads"], num_hidden_layers=U["layers"],
                                   num_key_value_heads=cfg["kv"])

    processor = types.SimpleNamespace(tokenizer=StubTokenizer())
    originals = vlm_mod.Qwen3VLForConditionalGeneration, head_mod.get_qwen_config
    vlm_mod.Qwen3VLForConditionalGeneration = tiny_vlm
    vlm_mod.AutoProcessor = types.SimpleNamespace(from_pretrained=lambda path: processor)
    head_mod.get_qwen_config = tiny_config

    rng = np.random.default_rng(0)
    det_anchor = np.concatenate([rng.uniform(-12, 12, (NUM_DET, 2)), rng.uniform(-2, 1, (NUM_DET, 1)),
                                 rng.uniform(0.0, 1.5, (NUM_DET, 3)),
                                 np.stack([np.sin(a := rng.uniform(-np.pi, np.pi, NUM_DET)), np.cos(a)], -1),
                                 np.zeros((NUM_DET, 3))], -1).astype(np.float32)
    map_anchor = np.stack([rng.uniform(-15, 15, (NUM_MAP, NUM_SAMPLE)), rng.uniform(-30, 30, (NUM_MAP, NUM_SAMPLE))],
                          -1).astype(np.float32)
    motion_anchor = rng.normal(0, 4, (NUM_CLS, FUT_MODE, FUT_TS, 2)).astype(np.float32)
    for name, array in (("det", det_anchor), ("map", map_anchor), ("motion", motion_anchor)):
        np.save(tmp / f"{name}.npy", array)
    torch.save({}, tmp / "vae.pth")
    (tmp / "vlm").mkdir()

    attn = lambda dims: dict(type="MultiheadFlashAttention", embed_dims=dims, num_heads=GROUPS,  # noqa: E731
                             batch_first=True, dropout=0.1)
    single = ["concat", "gnn", "inter_gnn", "norm", "split", "deformable", "concat", "ffn", "norm", "split",
              "refine"]
    temporal = single[:1] + ["temp_gnn"] + single[1:]
    box_kps = dict(type="SparseBox3DKeyPointsGenerator", num_learnable_pts=6,
                   fix_scale=[[0, 0, 0], [0.45, 0, 0], [-0.45, 0, 0], [0, 0.45, 0], [0, -0.45, 0], [0, 0, 0.45],
                              [0, 0, -0.45]])
    deform = lambda kps: dict(type="DeformableFeatureAggregation", embed_dims=EMBED, num_groups=GROUPS,  # noqa: E731
                              num_levels=4, num_cams=VIEWS, attn_drop=0.15, use_deformable_func=True,
                              use_camera_embed=True, residual_mode="cat", kps_generator=kps)
    box_encoder = dict(type="SparseBox3DEncoder", vel_dims=3, embed_dims=[8, 2, 2, 4], mode="cat",
                       output_fc=False, in_loops=1, out_loops=4)
    decoder = dict(
        type="UnifiedPerceptionDecoder", embed_dims=EMBED, task_select=["det", "map", "ego", "motion"],
        query_select=["det", "map", "ego", "motion"], num_stage1_layers=3, num_stage2_layers=3,
        num_single_frame_decoder=1, decouple_attn=True, use_vlm_in_stage2=True,
        operation_order=single + temporal * 5,
        det_instance_bank=dict(type="InstanceBank", num_anchor=NUM_DET, embed_dims=EMBED, anchor=str(tmp / "det.npy"),
                               anchor_handler=dict(type="SparseBox3DKeyPointsGenerator"), num_temp_instances=8,
                               confidence_decay=0.6, feat_grad=False),
        map_instance_bank=dict(type="InstanceBank", num_anchor=NUM_MAP, embed_dims=EMBED, anchor=str(tmp / "map.npy"),
                               anchor_handler=dict(type="SparsePoint3DKeyPointsGenerator"), num_temp_instances=0,
                               confidence_decay=0.6, feat_grad=True),
        ego_instance_bank=dict(type="EgoInstanceBank", embed_dims=EMBED, anchor_type="nus", num_temp_instances=1,
                               feature_map_scale=GRID),
        det_anchor_encoder=box_encoder,
        map_anchor_encoder=dict(type="SparsePoint3DEncoder", embed_dims=EMBED, num_sample=NUM_SAMPLE),
        motion_anchor_encoder=box_encoder,
        graph_model=dict(type="SeparateAttention", query_select=["det", "map", "ego", "motion"],
                         separate_list=[["det"], ["map"]], decouple_list=[True, False],
                         attn=[attn(2 * EMBED), attn(EMBED)]),
        temp_graph_model=dict(type="TemporalSeparateAttention", query_select=["det", "map", "ego", "motion"],
                              query_list=[["det"], ["map"], ["ego"]], key_list=[["det"], ["map"], ["det", "map"]],
                              decouple_list=[True, False, False], attn=[attn(2 * EMBED), attn(EMBED), attn(EMBED)]),
        inter_graph_model=dict(type="InteractiveAttention", query_select=["det", "map", "ego", "motion"],
                               query_list=[["ego"]], key_list=[["det", "map"]], decouple_list=[False],
                               attn=[attn(EMBED)]),
        det_deformable=deform(box_kps),
        map_deformable=deform(dict(type="SparsePoint3DKeyPointsGenerator", embed_dims=EMBED, num_sample=NUM_SAMPLE,
                                   num_learnable_pts=3, fix_height=(0, 0.5, -0.5, 1, -1), ground_height=-1.84023)),
        ego_deformable=deform(box_kps),
        ffn=dict(type="AsymmetricFFN", in_channels=2 * EMBED, pre_norm=dict(type="LN"), embed_dims=EMBED,
                 feedforward_channels=4 * EMBED, num_fcs=2, ffn_drop=0.1, act_cfg=dict(type="ReLU", inplace=True)),
        norm_layer=dict(type="LN", normalized_shape=EMBED),
        det_refine_layer=dict(type="SparseBox3DRefinementModule", embed_dims=EMBED, num_cls=NUM_CLS, refine_yaw=True,
                              with_quality_estimation=True),
        map_refine_layer=dict(type="SparsePoint3DRefinementModule", embed_dims=EMBED, num_sample=NUM_SAMPLE,
                              num_cls=NUM_MAP_CLS),
        ego_refine_layer=dict(type="EgoStatusRefinementModule", embed_dims=EMBED, status_dims=6),
        motion_refine_layer=dict(type="SparseMotionRefinementModule", embed_dims=EMBED, fut_ts=FUT_TS,
                                 fut_mode=FUT_MODE),
        motion_anchor=str(tmp / "motion.npy"))
    vae = dict(type="VAERes3D",
               encoder_cfg=dict(type="Encoder2D", ch=8, out_ch=8, ch_mult=(1, 2), num_res_blocks=1,
                                attn_resolutions=(50,), dropout=0.0, resamp_with_conv=True, in_channels=16,
                                resolution=200, z_channels=8, double_z=False),
               decoder_cfg=dict(type="Decoder3D", ch=8, out_ch=16, ch_mult=(1, 2), num_res_blocks=1,
                                attn_resolutions=(50,), dropout=0.0, resamp_with_conv=True, in_channels=16,
                                resolution=200, z_channels=4, give_pre_end=False),
               num_classes=18, expansion=8, vqvae_cfg=None)
    loss = dict(type="FlowPlanningLoss", use_min_snr_loss=True, min_snr_gamma=5.0, loss_weight=1.0,
                hybrid_loss_weight=0.5, detach_window_size=3)
    head = head_mod.QwenVL3APlanningHead(
        pretrained_path=str(tmp / "vlm"), action_dim=2, action_horizon=6, dtype="float32", train_vlm=False,
        loss_planning=loss, occworld_vae_config=vae, occworld_vae_path=str(tmp / "vae.pth"), feat_grad=True,
        feature_source="raw", unified_decoder_cfg=decoder, lora_cfg=LORA, driving_deepstack=True,
        inference_attn_impl="eager", attn_implementation="sdpa")
    vlm_mod.Qwen3VLForConditionalGeneration, head_mod.get_qwen_config = originals
    # torch.compile of the level fusion is an optimisation only; run it eagerly.
    head.adaptive_feature_fusion = types.MethodType(head_mod.QwenVL3APlanningHead.adaptive_feature_fusion, head)
    return head.eval(), head_mod


def randomize(head: nn.Module, gen: torch.Generator) -> None:
    """Every float parameter and BatchNorm statistic random, off its init value, so a swapped tensor shows."""
    with torch.no_grad():
        for name, p in head.named_parameters():
            if name.endswith("fix_scale") or name.endswith("anchor"):
                continue  # key-point offsets, anchors: configuration, kept as given
            scale = 0.3 if p.ndim < 2 else (1.0 / max(1, p.shape[-1])) ** 0.5
            base = 1.0 if "norm" in name and p.ndim == 1 and "bias" not in name else 0.0
            p.copy_(base + scale * torch.randn(p.shape, generator=gen))
        for name, buf in head.named_buffers():
            if name.endswith("running_mean"):
                buf.copy_(0.1 * torch.randn(buf.shape, generator=gen))
            elif name.endswith("running_var"):
                buf.copy_(0.5 + torch.rand(buf.shape, generator=gen))


# --- inputs -----------------------------------------------------------------------------------------------
def cameras(gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Six cameras around the car, each looking outward, 96×64 images -> intrinsics (B, 6, 3, 3),
    cam_to_lidar (B, 6, 4, 4); UniDriveVLA's projection_mat is K · inverse(cam_to_lidar)."""
    intrinsics, extrinsics = [], []
    for b in range(B):
        per_view = []
        for v in range(VIEWS):
            yaw = np.deg2rad([0, 60, -60, 120, -120, 180][v]) + 0.05 * float(torch.randn(1, generator=gen))
            forward = np.array([np.sin(-yaw), np.cos(yaw), 0.0])  # lidar: x right, y forward
            right = np.array([np.cos(yaw), np.sin(yaw), 0.0])
            down = np.array([0.0, 0.0, -1.0])
            rot = np.stack([right, down, forward])  # camera (x right, y down, z forward) <- lidar
            extr = np.eye(4)
            extr[:3, :3], extr[:3, 3] = rot, -rot @ np.array([0.0, 0.5 * b, 1.6])
            intr = np.eye(3)
            intr[0, 0] = intr[1, 1] = 40.0
            intr[0, 2], intr[1, 2] = IMAGE_WH[0] / 2, IMAGE_WH[1] / 2
            per_view.append((intr, np.linalg.inv(extr)))
        intrinsics.append([k for k, _ in per_view])
        extrinsics.append([e for _, e in per_view])
    return (torch.tensor(np.array(intrinsics), dtype=torch.float32),
            torch.tensor(np.array(extrinsics), dtype=torch.float32))


def prefix_inputs(head, gen: torch.Generator) -> dict:
    """Prefix ids with 6 image blocks and two prompt lengths (right padding), embeddings and DeepStack."""
    cfg = head.qwen3_vl_with_expert.qwen3_vl.config
    per_view = (GRID[0] // 2) * (GRID[1] // 2)
    rows, lengths = [], []
    for b, prompt_len in enumerate((9, 14)):
        ids = []
        for v in range(VIEWS):
            ids += [VOCAB + v, 11, cfg.vision_start_token_id] + [cfg.image_token_id] * per_view + [
                cfg.vision_end_token_id, 11]
        ids += torch.randint(20, VOCAB, (prompt_len,), generator=gen).tolist()
        rows.append(ids)
        lengths.append(len(ids))
    n = max(lengths)
    input_ids = torch.zeros(B, n, dtype=torch.long)
    for b, ids in enumerate(rows):
        input_ids[b, :len(ids)] = torch.tensor(ids)
    pad = input_ids != 0
    visual = input_ids == cfg.image_token_id
    embeds = torch.randn(B, n, U["hidden"], generator=gen)
    deepstack = [torch.randn(int(visual.sum()), U["hidden"], generator=gen) for _ in range(U["layers"])]
    raw = [torch.randn(B * VIEWS * GRID[0] * GRID[1], VIS_DIM, generator=gen) for _ in range(4)]
    grids = torch.tensor([[1, *GRID]] * (B * VIEWS))
    return dict(input_ids=input_ids, pad=pad, visual=visual, embeds=embeds, deepstack=deepstack, raw=raw,
                grids=grids, lengths=lengths)


def run(head, head_mod, mods, gen: torch.Generator) -> tuple[dict, dict]:
    """forward_test with its image/prompt front replaced by given tensors; returns (inputs, outputs)."""
    pre = prefix_inputs(head, gen)
    intrinsics, cam_to_lidar = cameras(gen)
    k4 = torch.zeros(B, VIEWS, 4, 4)
    k4[..., :3, :3], k4[..., 3, 3] = intrinsics, 1.0
    projection = (k4.double() @ torch.linalg.inv(cam_to_lidar.double())).float()
    image_wh = torch.tensor(IMAGE_WH).expand(B, VIEWS, 2).clone()
    command = torch.nn.functional.one_hot(torch.tensor([2, 0]), 3).float()
    # CAN acceleration / rotation rate as vlga derives them from its planar status (a_z = g, no roll / pitch
    # rate; vlga.conventions.ego_status), so the GT-status path can be fed from vlga's batch keys.
    planar_accel, yaw_rate = torch.randn(B, 2, generator=gen), 0.2 * torch.randn(B, generator=gen)
    ego_status = torch.randn(B, 10, generator=gen)
    ego_status[:, :6] = torch.stack([planar_accel[:, 1], -planar_accel[:, 0], torch.full((B,), 9.80665),
                                     torch.zeros(B), torch.zeros(B), yaw_rate], dim=-1)
    hist = torch.randn(B, 4, 2, generator=gen) * 2.0
    noise = torch.randn(B, 6, 2, generator=gen)
    actions = torch.randn(B, 6, 2, generator=gen)
    train_noise = torch.randn(B, 6, 2, generator=gen)
    train_t = torch.tensor([0.83, 0.12])
    fut_mask = torch.tensor([[1, 1, 1, 1, 1, 1], [1, 1, 1, 1, 0, 0]], dtype=torch.float32)
    x_train = train_t[:, None, None] * train_noise + (1 - train_t[:, None, None]) * actions

    rec: dict = {}
    prompt_only = max(pre["lengths"])
    prefix_att = torch.zeros_like(pre["pad"], dtype=torch.long)
    for b, n in enumerate(pre["lengths"]):
        prefix_att[b, :n] = 1

    def driving_batch(img=None, command=None, ego_status=None, hist_traj=None, gt_trajs=None):
        return head_mod.DrivingBatch(images=img, image_masks={}, tokenized_prompt=pre["input_ids"],
                                     tokenized_prompt_mask=pre["pad"].long(), command=command, ego_status=ego_status)

    def embed_prefix(batch):
        return (pre["embeds"], pre["pad"], prefix_att, pre["grids"], pre["input_ids"], pre["deepstack"], pre["raw"],
                prompt_only)

    def wrap(obj, name, after):
        original = getattr(obj, name)

        def wrapped(*args, **kwargs):
            out = original(*args, **kwargs)
            after(out, args, kwargs, original)
            return out
        setattr(obj, name, wrapped)

    head._build_driving_batch = driving_batch
    head.embed_prefix = embed_prefix
    wrap(head, "project_and_reshape_features", lambda out, a, k, f: rec.__setitem__("feature_maps", out))
    wrap(head.unified_decoder, "forward_stage1", lambda out, a, k, f: rec.__setitem__("stage1", out))
    wrap(head.unified_decoder, "forward_stage2", lambda out, a, k, f: rec.__setitem__("stage2", out))
    wrap(head, "embed_perception", lambda out, a, k, f: rec.__setitem__("perception_embs", out[0]))
    wrap(head, "get_position_ids", lambda out, a, k, f: rec.__setitem__("prefix_positions", out[0]))

    def on_model(out, args, kwargs, original):
        embeds = kwargs["inputs_embeds"]
        if embeds[1] is not None:
            rec["perception_out"] = out[0][1]

    wrap(head.qwen3_vl_with_expert, "forward", on_model)

    steps = []
    original_step = head._denoise_step

    def denoise(batch, cached_pad_masks, past_key_values, x_t, timestep, max_pos, **kwargs):
        v = original_step(batch, cached_pad_masks, past_key_values, x_t, timestep, max_pos, **kwargs)
        if not steps:
            rec["suffix_first"] = head.embed_suffix(batch, x_t, timestep, ego_status_pred=kwargs["ego_status_pred"],
                                                    use_gt_status=kwargs["use_gt_status"],
                                                    hist_traj=kwargs["hist_traj"])[0]
            rec["train_velocity"] = original_step(batch, cached_pad_masks, past_key_values, x_train, train_t,
                                                  max_pos, ego_status_pred=None, use_gt_status=True,
                                                  hist_traj=kwargs["hist_traj"])
            rec["train_suffix"] = head.embed_suffix(batch, x_train, train_t, use_gt_status=True,
                                                    hist_traj=kwargs["hist_traj"])[0]
        steps.append((x_t.clone(), timestep.clone(), v))  # the sampler advances its time in place
        return v

    head._denoise_step = denoise
    outputs = {}
    for mode, use_gt in (("gt", True), ("predicted", False)):
        steps.clear()
        for bank in ("det_instance_bank", "map_instance_bank", "ego_instance_bank"):
            getattr(head.unified_decoder, bank).reset()  # each run is the first frame of a sequence
        with torch.no_grad():
            result = head.forward_test(img=torch.zeros(B, VIEWS, 3, 4, 4), timestamp=torch.zeros(B),
                                       projection_mat=projection.clone(), image_wh=image_wh.clone(),
                                       gt_ego_fut_cmd=command, ego_status=ego_status, hist_traj=hist,
                                       noise=noise.clone(), use_gt_ego_status=use_gt)
        outputs[mode] = dict(trajectory=result["traj"], velocities=torch.stack([s[2] for s in steps]),
                             states=torch.stack([s[0] for s in steps]), times=torch.stack([s[1] for s in steps]),
                             suffix=rec["suffix_first"])
    # The training point is conditioned on the GT status, as in forward_train; its loss on that velocity.
    v_train = rec["train_velocity"]
    loss = head.loss_planning(v_train, train_noise - actions, train_t, gt_ego_fut_masks=fut_mask,
                              pred_x0=x_train - train_t[:, None, None] * v_train, gt_x0=actions)
    s1, s2 = rec["stage1"], rec["stage2"]
    shared = dict(
        prefix_positions=rec["prefix_positions"],
        **{f"feature_map_{i}": f for i, f in enumerate(rec["feature_maps"])},
        stage1_det_anchor=s1["det_predictions"][-1], stage1_det_feature=s1["det_instance_feature"],
        stage1_det_logits=s1["det_classifications"][-1], stage1_map_anchor=s1["map_predictions"][-1],
        stage1_map_feature=s1["map_instance_feature"], stage1_ego_feature=s1["ego_instance_feature"],
        stage1_motion_token=s1["motion_token"], perception_embs=rec["perception_embs"],
        perception_out=rec["perception_out"], ego_status=s2["ego_status_list"][-1].squeeze(1),
        det_anchor=s2["det_predictions"][-1], det_logits=s2["det_classifications"][-1],
        det_quality=s2["det_qualities"][-1], map_points=s2["map_predictions"][-1],
        map_logits=s2["map_classifications"][-1], motion_logits=s2["motion_cls_list"][-1],
        motion_trajs=s2["motion_reg_list"][-1], train_suffix=rec["train_suffix"], train_velocity=v_train,
        loss=loss.reshape(1))
    inputs = dict(prefix_embeds=pre["embeds"], prefix_ids=pre["input_ids"], prefix_valid=pre["pad"],
                  visual_mask=pre["visual"], **{f"deepstack_{i}": d for i, d in enumerate(pre["deepstack"])},
                  **{f"raw_{i}": r for i, r in enumerate(pre["raw"])}, projection_mat=projection,
                  intrinsics=intrinsics, cam_to_lidar=cam_to_lidar,
                  image_wh=image_wh, command_onehot=command, ego_status=ego_status, ego_accel=planar_accel,
                  ego_yaw_rate=yaw_rate, hist_traj=hist, noise=noise,
                  actions=actions, train_noise=train_noise, train_t=train_t, fut_mask=fut_mask)
    out = {**shared, **{f"{mode}.{k}": v for mode, d in outputs.items() for k, v in d.items()}}
    return inputs, out


#: Qwen3-VL's tokenizer length (151,643 BPE tokens + 26 added special tokens, as Qwen3's), before
#: UniDriveVLA adds its six view tokens and resizes the embedding to the sum. Not read from a real snapshot.
QWEN3_VL_TOKENIZER_LEN = 151669
RELEASE_CONFIGS = {"2b": "unidrivevla_stage2_2b.py", "8b": "unidrivevla_stage2_8b.py"}


def release_layout(mods, tmp: Path, size: str) -> dict[str, list[int]]:
    """Key -> shape of ``planning_head`` as the released stage-2 config builds it, on the meta device."""
    import copy
    import os

    head_mod = mods["unidrivevla.dense_heads.qwenvl3_vla_planning_head"]
    vlm_mod = mods["unidrivevla.dense_heads.unidrivevla_vlm_qwenvl3"]
    tokenizer = StubTokenizer()
    tokenizer.vocab = {f"t{i}": i for i in range(QWEN3_VL_TOKENIZER_LEN)}
    vlm_mod.AutoProcessor = types.SimpleNamespace(from_pretrained=lambda path: types.SimpleNamespace(
        tokenizer=tokenizer))
    rng = np.random.default_rng(0)
    for name, shape in (("det", (900, 11)), ("map", (100, 20, 2)), ("motion", (10, 6, 12, 2))):
        np.save(tmp / f"{size}_{name}.npy", rng.normal(size=shape).astype(np.float32))
    (tmp / "vlm").mkdir(exist_ok=True)
    torch.save({}, tmp / "vae.pth")
    os.environ.update(VLM_PRETRAINED_PATH=str(tmp / "vlm"), OCCWORLD_VAE_PATH=str(tmp / "vae.pth"))
    config = tmp / "src" / "nuScenes/projects/configs/UniDriveVLA" / RELEASE_CONFIGS[size]
    scope: dict = {}
    exec(compile(config.read_text(), str(config), "exec"), scope)  # a plain python config (mmcv style)
    kwargs = copy.deepcopy(scope["model"]["planning_head"])
    kwargs.pop("type")
    decoder = kwargs["unified_decoder_cfg"]
    decoder["det_instance_bank"]["anchor"] = str(tmp / f"{size}_det.npy")
    decoder["map_instance_bank"]["anchor"] = str(tmp / f"{size}_map.npy")
    decoder["motion_anchor"] = str(tmp / f"{size}_motion.npy")
    # Target assigners, box coders and losses hold no tensors; they are left out rather than stubbed.
    for key in [k for k in decoder if k.endswith(("_sampler", "_decoder")) or k.startswith("loss_")]:
        decoder[key] = None
    with torch.device("meta"):
        head = head_mod.QwenVL3APlanningHead(**kwargs)
    return {f"planning_head.{k}": list(v.shape) for k, v in head.state_dict().items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mirror", type=Path, required=True, help="UniDriveVLA bare git repository")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "data")
    parser.add_argument("--layouts", action="store_true",
                        help="also write the released 2B / 8B models' key -> shape layouts (built on meta)")
    args = parser.parse_args()
    from safetensors.torch import save_file

    torch.set_grad_enabled(False)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        (tmp / "src").mkdir()
        commit = checkout(args.mirror, tmp / "src")
        install_stubs(tmp / "src")
        mods = import_unidrivevla()
        head, head_mod = build_head(mods, tmp)
        gen = torch.Generator().manual_seed(2026)
        randomize(head, gen)
        weights = {f"planning_head.{k}": v.contiguous() for k, v in head.state_dict().items()}
        inputs, outputs = run(head, head_mod, mods, gen)
        layouts = {size: release_layout(mods, tmp, size) for size in RELEASE_CONFIGS} if args.layouts else {}
    args.out.mkdir(parents=True, exist_ok=True)
    tensors = {**{f"weights/{k}": v for k, v in weights.items()}, **{f"inputs/{k}": v for k, v in inputs.items()},
               **{f"outputs/{k}": v for k, v in outputs.items()}}
    meta = dict(source="xiaomi-research/unidrivevla", commit=commit, generator=Path(__file__).name,
                sizes=json.dumps(dict(B=B, views=VIEWS, grid=GRID, vision_dim=VIS_DIM, u=U, expert=EXPERT,
                                      embed=EMBED, groups=GROUPS, det=NUM_DET, map=NUM_MAP, sample=NUM_SAMPLE,
                                      classes=NUM_CLS, map_classes=NUM_MAP_CLS, fut_ts=FUT_TS, fut_mode=FUT_MODE,
                                      vocab=VOCAB, image_wh=IMAGE_WH, lora=LORA)))
    save_file({k: v.detach().float().clone() if v.is_floating_point() else v.clone()
               for k, v in tensors.items()}, str(args.out / "unidrivevla_tiny.safetensors"), metadata=meta)
    for size, layout in layouts.items():
        with gzip.open(args.out / f"unidrivevla_{size}_layout.json.gz", "wt") as f:
            json.dump({"source": "xiaomi-research/unidrivevla", "commit": commit, "config": RELEASE_CONFIGS[size],
                       "tensors": layout}, f)
    print(f"{len(weights)} weights, {len(inputs)} inputs, {len(outputs)} outputs, "
          f"{', '.join(f'{s}: {len(t)} release keys' for s, t in layouts.items())} -> {args.out}")


if __name__ == "__main__":
    main()
