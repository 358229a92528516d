"""Under data parallelism the pointmap loss's averaged gradients equal one mean over every rank's valid pixels."""

import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from vlga.heads.pointmap_loss import pointmap_loss

B_FLOOR = 0.1


def inputs():
    """(4, 5, 3) points and conf logits; the first two samples mostly valid, the last two mostly not."""
    gen = torch.Generator().manual_seed(0)
    pred, gt = torch.randn(4, 5, 3, generator=gen), 3 * torch.randn(4, 5, 3, generator=gen)
    conf = torch.randn(4, 5, generator=gen)
    valid = torch.rand(4, 5, generator=gen) < torch.tensor([0.9, 0.9, 0.2, 0.2])[:, None]
    valid[2, 0] = True  # every rank has a valid pixel
    return pred, conf, gt, valid


def _rank(rank: int, world: int, init: str, out) -> None:
    dist.init_process_group("gloo", init_method=init, rank=rank, world_size=world)
    pred, conf, gt, valid = inputs()
    pred.requires_grad_(True)
    half = slice(2 * rank, 2 * rank + 2)  # as a distributed sampler splits the global batch of 4
    pointmap_loss(pred[half], conf[half], gt[half], valid[half], B_FLOOR).backward()
    grad = pred.grad.clone()
    dist.all_reduce(grad)  # DDP: the ranks' gradients averaged
    if rank == 0:
        out.put(grad / world)
    dist.destroy_process_group()


def test_two_ranks_average_to_the_global_mean_gradient(tmp_path):
    pred, conf, gt, valid = inputs()
    assert valid[:2].sum() != valid[2:].sum()  # per-rank means would weight the ranks' pixels unequally
    pred.requires_grad_(True)
    pointmap_loss(pred, conf, gt, valid, B_FLOOR).backward()
    context = mp.get_context("spawn")
    out = context.Queue()
    procs = [context.Process(target=_rank, args=(r, 2, f"file://{tmp_path / 'init'}", out)) for r in range(2)]
    for p in procs:
        p.start()
    ddp_grad = out.get(timeout=120)
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    torch.testing.assert_close(ddp_grad, pred.grad)
