"""The YOLOv8/11 loss and the task-aligned assigner on controlled inputs, and overfitting 8 real images."""
from __future__ import annotations

import torch

from dsops.train.assigner import TaskAlignedAssigner
from dsops.train.boxes import box_iou_ciou
from dsops.train.loss import DetectionLoss, pad_targets


def test_ciou_of_identical_boxes_is_one_and_penalises_offsets():
    a = torch.tensor([[10.0, 10, 50, 40]])
    assert torch.allclose(box_iou_ciou(a, a), torch.ones(1), atol=1e-6)
    shifted = a + torch.tensor([[5.0, 0, 5, 0]])
    iou = box_iou_ciou(a, shifted, ciou=False)
    ciou = box_iou_ciou(a, shifted)
    assert torch.allclose(iou, torch.tensor([30 * 35 / (40 * 30 * 2 - 35 * 30)]), atol=1e-5)
    assert ciou < iou  # the centre-distance term


def test_assigner_picks_top_k_anchors_inside_the_box_and_resolves_conflicts():
    # 1-D row of 20 anchors at x = 0.5 .. 19.5, y = 0.5; one class.
    anchors = torch.stack([torch.arange(20) + 0.5, torch.full((20,), 0.5)], 1)
    pd_boxes = torch.cat([anchors - 1, anchors + 1], 1)[None]               # (1, 20, 4)
    pd_scores = torch.full((1, 20, 1), 0.5)
    gt = torch.tensor([[[2.0, 0, 8, 1], [6.0, 0, 14, 1]]])                  # overlapping boxes
    asg = TaskAlignedAssigner(1, topk=3)(pd_scores, pd_boxes, anchors, torch.zeros(1, 2, dtype=torch.long), gt,
                                         torch.ones(1, 2, dtype=torch.bool))
    fg = asg.fg[0].nonzero().flatten().tolist()
    assert all(2 <= a < 14 for a in fg) and 3 <= len(fg) <= 6
    assert asg.scores[0, ~asg.fg[0]].abs().sum() == 0
    assert asg.scores.max() <= 1.0 and asg.scores[0, asg.fg[0]].min() > 0


def test_pad_targets_groups_boxes_per_image():
    t = torch.tensor([[1, 2, 0, 0, 4, 4], [0, 1, 1, 1, 5, 5], [1, 3, 2, 2, 6, 6.0]])
    labels, boxes, mask = pad_targets(t, 3, "cpu")
    assert labels.tolist() == [[1, 0], [2, 3], [0, 0]]
    assert mask.tolist() == [[True, False], [True, True], [False, False]]
    assert boxes[1, 1].tolist() == [2, 2, 6, 6]


def test_loss_is_finite_with_and_without_boxes():
    torch.manual_seed(0)
    feats = [torch.randn(2, 64 + 3, s, s, requires_grad=True) for s in (8, 4, 2)]
    loss_fn = DetectionLoss(3, [8, 16, 32])
    loss, parts = loss_fn(feats, torch.tensor([[0, 1, 4.0, 4, 40, 30], [1, 2, 10, 10, 60, 60]]))
    assert torch.isfinite(loss) and (parts > 0).all()
    loss.backward()
    assert all(torch.isfinite(f.grad).all() for f in feats)
    loss, parts = loss_fn(feats, torch.zeros(0, 6))          # background-only batch: class loss only
    assert torch.isfinite(loss) and parts[0] == 0 and parts[2] == 0 and parts[1] > 0


def test_loss_falls_when_overfitting_8_images(synth_manifest):
    from dsops.core.manifest import Manifest
    from dsops.data import DetectionDataset, collate
    from dsops.models import build_model

    torch.manual_seed(0)
    m = Manifest.read(synth_manifest)
    ds = DetectionDataset(m, [s for s in m.select(split="train") if s.boxes][:8], 96, augment=False)
    images, targets, _ = collate([ds[i] for i in range(len(ds))])
    x = images.float() / 255
    model = build_model("yolo11n", nc=len(m.classes)).train()
    loss_fn = DetectionLoss(model.nc, model.stride.tolist(), model.reg_max)
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3)
    first = None
    for step in range(30):
        loss, parts = loss_fn(model(x), targets)
        assert torch.isfinite(loss)
        first = first if first is not None else loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.5 * first, (first, loss.item())


def _random_batch(seed: int, nc: int = 3, b: int = 4, n: int = 12):
    g = torch.Generator().manual_seed(seed)
    feats = [torch.randn(b, 64 + nc, s, s, generator=g) * 2 for s in (16, 8, 4)]
    xy, wh = torch.rand(n, 2, generator=g) * 100, torch.rand(n, 2, generator=g) * 60 + 4
    targets = torch.cat([torch.randint(0, b, (n, 1), generator=g).float(),
                         torch.randint(0, nc, (n, 1), generator=g).float(), xy, xy + wh], 1)
    return feats, targets


def test_loss_and_assigner_read_nothing_back_from_the_device():
    """On the meta device every value is unknown, so any host read (.item(), bool(), int(), boolean-mask indexing,
    nonzero) raises: the loss running there shows a GPU step would not wait for the GPU. Targets stay on the CPU, as
    the loader gives them."""
    feats, targets = _random_batch(0)
    meta = [f.to("meta").requires_grad_(True) for f in feats]
    loss, parts = DetectionLoss(3, [8, 16, 32]).to("meta")(meta, targets)
    assert loss.device.type == "meta" and parts.shape == (3,)
    loss.backward()
    assert meta[0].grad is not None and meta[0].grad.device.type == "meta"


def test_dense_box_and_dfl_terms_equal_sums_over_the_positives():
    """The box / DFL terms run over every anchor weighted 0 off the positives; that equals the sums over the positives
    alone (the reference's formulation, with boolean indexing)."""
    from dsops.train.boxes import make_anchor_grid, xyxy_to_ltrb
    from dsops.train.loss import dfl

    feats, targets = _random_batch(1)
    fn = DetectionLoss(3, [8, 16, 32])
    _, parts = fn(feats, targets)
    x = torch.cat([f.flatten(2) for f in feats], 2).transpose(1, 2)
    distri, logits = x.split((64, 3), -1)
    points, stride = make_anchor_grid([f.shape[2:] for f in feats], fn.strides, "cpu")
    pred = fn.decode(distri, points)
    asg = fn.assigner(logits.sigmoid(), pred * stride, points * stride, *pad_targets(targets, 4, "cpu"))
    norm = asg.scores.sum().clamp(min=1.0)
    fg = asg.fg
    assert 0 < fg.sum() < fg.numel()
    weight = asg.scores.sum(-1)[fg]
    tgt = asg.bboxes / stride
    box = ((1 - box_iou_ciou(pred[fg], tgt[fg])) * weight).sum() / norm
    ltrb = xyxy_to_ltrb(tgt, points, 15)[fg]
    dfl_term = (dfl(distri[fg].reshape(-1, 16), ltrb.reshape(-1)).view(-1, 4).mean(-1) * weight).sum() / norm
    want = torch.stack((box * 7.5, dfl_term * 1.5))
    assert torch.allclose(parts[[0, 2]], want, rtol=1e-6, atol=0)


def test_dfl_equals_the_two_bin_cross_entropy():
    import torch.nn.functional as F

    from dsops.train.loss import dfl

    g = torch.Generator().manual_seed(2)
    logits, target = torch.randn(50, 16, generator=g), torch.rand(50, generator=g) * 14.99
    left = target.long()
    wl = (left + 1).float() - target
    want = F.cross_entropy(logits, left, reduction="none") * wl + \
        F.cross_entropy(logits, left + 1, reduction="none") * (1 - wl)
    assert torch.allclose(dfl(logits, target), want, rtol=1e-6, atol=1e-6)
