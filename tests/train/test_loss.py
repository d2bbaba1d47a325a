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
