"""Left equivariance of sampling an EDF energy: moving the scene (and where chains start)
moves every sampled pose the same way, for the same random numbers."""

import pytest
import torch

from edf_ros.geometry import random_transform, transform_points
from edf_ros.model import EDFConfig, EDFModel
from edf_ros.model._config import EncoderConfig
from edf_ros.sampling import SamplerConfig, sample_poses

F64 = torch.float64


def small_pick_model() -> EDFModel:
    encoder = EncoderConfig(irreps_hidden="4x0e+2x1o+1x2e", lmax=2, num_layers=1, radial_hidden=8)
    previous = torch.get_default_dtype()
    torch.set_default_dtype(F64)  # e3nn constants in float64
    try:
        torch.manual_seed(2)
        return EDFModel(
            EDFConfig(
                mode="pick",
                descriptor_irreps="4x0e+2x1o+1x2e",
                scene_encoder=encoder,
                scene_voxel_size_m=0.0,
            )
        )
    finally:
        torch.set_default_dtype(previous)


@pytest.mark.parametrize(
    "init_candidates, pooled, paired",
    [(0, False, False), (200, False, False), (200, True, False), (200, False, True)],
    ids=["uniform-start", "anchored-start", "aligned-pool-and-body-anchors", "matched-pairs"],
)
def test_sampled_poses_move_with_the_scene(init_candidates, pooled, paired):
    model = small_pick_model()
    generator = torch.Generator().manual_seed(0)
    scene = torch.rand(300, 3, generator=generator, dtype=F64) * torch.tensor(
        [0.2, 0.2, 0.05], dtype=F64
    )
    colour = torch.rand(300, 3, generator=generator, dtype=F64)
    delta = random_transform(1, (-0.5,) * 3, (0.5,) * 3, generator, F64)[0]
    config = SamplerConfig(
        num_chains=16,
        init_candidates=init_candidates,
        anchor_query_points=pooled,
        mh_steps=15,
        langevin_steps=5,
        refine_steps=5,
    )
    box = ((0.0, 0.0, 0.0), (0.2, 0.2, 0.1))

    def run(points, frame):
        with torch.no_grad():
            encoded = model.encode_scene_points(points, colour)
            grasp = model.encode_grasp_points(None)

        def energy(poses):
            return model.energy(poses, encoded, grasp)

        generator = torch.Generator().manual_seed(7)
        extra = {}
        if pooled:  # as inference and training negatives start: aligned poses too, and
            # anchored starts that put a body-frame point (not the origin) on the scene
            with torch.no_grad():
                extra["start_pool"] = model.start_pool(encoded, grasp, 100, generator)
            extra["anchor_body_points"] = torch.tensor([[0.0, 0.01, -0.05]], dtype=F64)
        if paired:  # as place starts: query points on their best-matching scene points
            with torch.no_grad():
                extra["anchor_pairs"] = model.matched_pairs(encoded, grasp, 20)
        return sample_poses(
            energy,
            config,
            *box,
            generator,
            init_frame=frame,
            dtype=F64,
            anchor_points=points,
            **extra,
        )

    reference = run(scene, None)
    moved = run(transform_points(delta, scene), delta)
    assert torch.allclose(moved.chain_poses, delta @ reference.chain_poses, atol=1e-6)
    assert torch.allclose(moved.chain_energies, reference.chain_energies, rtol=1e-6, atol=1e-9)
