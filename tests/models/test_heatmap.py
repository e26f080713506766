import torch

from semnav.models.heatmap import (
    MapGeometry,
    gaussian_kernel1d,
    mean_logit_grid,
    sample_map,
    segmentation_heatmap,
)

GEO = MapGeometry(size_m=18.0, resolution_m=0.2, x_min_m=-1.0, y_min_m=-9.0)


def test_geometry_cells_and_grid_coords() -> None:
    assert GEO.cells == 90
    uv = GEO.to_grid_coords(torch.tensor([[-1.0, -9.0], [17.0, 9.0], [8.0, 0.0]]))
    assert torch.allclose(uv, torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0]]))


def test_kernel_is_normalised() -> None:
    k = gaussian_kernel1d(5.0)
    assert k.numel() == 31
    assert abs(float(k.sum()) - 1.0) < 1e-6


def test_mean_logit_is_density_invariant() -> None:
    xy = torch.tensor([[[2.05, 0.05], [2.05, 0.05], [2.05, 0.05], [4.05, 0.05]]])
    margin = torch.tensor([[1.0, 3.0, 2.0, -1.0]])
    mean, count = mean_logit_grid(xy, margin, GEO)
    i, j = int((2.05 + 1) / 0.2), int((0.05 + 9) / 0.2)
    assert float(mean[0, i, j]) == 2.0 and float(count[0, i, j]) == 3.0
    # ten times the points in the same cell: same mean
    mean2, _ = mean_logit_grid(xy[:, :1].repeat(1, 10, 1), torch.full((1, 10), 2.0), GEO)
    assert float(mean2[0, i, j]) == 2.0


def test_heatmap_signs_and_unseen() -> None:
    # a 2 m x 2 m patch of traversable points ahead, a 2 m x 2 m obstacle patch to the left
    g = torch.stack(
        torch.meshgrid(torch.arange(4.0, 6.0, 0.1), torch.arange(-1.0, 1.0, 0.1), indexing="ij"), -1
    )
    trav = g.reshape(-1, 2)
    obst = trav + torch.tensor([0.0, 5.0])
    xy = torch.cat([trav, obst]).unsqueeze(0)
    margin = torch.cat([torch.full((len(trav),), 2.0), torch.full((len(obst),), -2.0)]).unsqueeze(0)
    iseg = segmentation_heatmap(xy, margin, GEO, sigma_px=5.0)
    assert iseg.shape == (1, 90, 90)
    vals = sample_map(iseg, torch.tensor([[[5.0, 0.0], [5.0, 5.0], [14.0, -7.0]]]), GEO)[0]
    assert vals[0] > 1.3  # traversable
    assert vals[1] < 0.7  # non-traversable
    assert abs(float(vals[2]) - 1.0) < 1e-4  # unseen
    assert float(iseg.min()) >= 0.0 and float(iseg.max()) <= 2.0


def test_heatmap_ignores_invalid_and_off_map_points() -> None:
    xy = torch.tensor([[[5.0, 0.0], [50.0, 0.0], [5.0, 0.0]]])
    margin = torch.tensor([[float("nan"), -5.0, -5.0]])
    valid = torch.tensor([[True, True, False]])
    iseg = segmentation_heatmap(xy, margin, GEO, valid=valid)
    assert torch.allclose(iseg, torch.ones_like(iseg))
