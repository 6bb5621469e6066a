"""Differentiable kinematics of the arm: a pytorch-kinematics chain built from the same MJCF
MuJoCo loads, batched forward kinematics and Jacobians of the flange.

pytorch-kinematics 0.10 looks MuJoCo's joint types up in a dict keyed by ``mjtJoint`` members;
with mujoco >= 4 and numpy 2 the types come back as ``np.int32`` and the lookup raises
``KeyError``. :func:`_patch_joint_types` re-keys that dict by ``int`` once.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from cbnirl.sim.arm.ur5e import ur5e_mjcf


@functools.cache
def _patch_joint_types() -> None:
    import pytorch_kinematics.mjcf as pk_mjcf

    pk_mjcf.JOINT_TYPE_MAP = {int(k): v for k, v in pk_mjcf.JOINT_TYPE_MAP.items()}


def arm_chain(xml: str | None = None, end: str = "link6", dtype=torch.float64):
    """The serial chain from the base to ``end`` (the flange site lives in ``link6``).

    Parameters
    ----------
    xml : str, optional
        MJCF text (default: :func:`~cbnirl.sim.arm.ur5e.ur5e_mjcf`).
    end : str
        The end body's name.
    dtype : torch.dtype
        float64 by default: the checks against MuJoCo are at 1e-6 m.
    """
    import pytorch_kinematics as pk

    _patch_joint_types()
    chain = pk.build_chain_from_mjcf(xml or ur5e_mjcf())
    return pk.SerialChain(chain, end).to(dtype=dtype)


def flange_offset(xml: str | None = None) -> np.ndarray:
    """The flange site's pose ``(4, 4)`` in its body's frame (read from MuJoCo)."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(xml or ur5e_mjcf())
    site = model.site("flange")
    out = np.eye(4)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, site.quat)
    out[:3, :3] = mat.reshape(3, 3)
    out[:3, 3] = site.pos
    return out


class ArmKinematics:
    """Batched flange poses and Jacobians of configurations ``q (B, 6)`` (torch, float64)."""

    def __init__(self, xml: str | None = None) -> None:
        self.xml = xml  # None: the UR5e of ur5e_mjcf()
        self.chain = arm_chain(xml)
        self.offset = torch.as_tensor(flange_offset(xml), dtype=torch.float64)

    def forward(self, q: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Flange poses ``(B, 4, 4)`` in the base frame."""
        q = torch.as_tensor(q, dtype=torch.float64).reshape(-1, 6)
        return self.chain.forward_kinematics(q).get_matrix() @ self.offset

    def jacobian(self, q: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Geometric Jacobians ``(B, 6, 6)`` of the flange origin: rows (v, omega)."""
        q = torch.as_tensor(q, dtype=torch.float64).reshape(-1, 6)
        return self.chain.jacobian(q, locations=self.offset[:3, 3].expand(q.shape[0], 3))

    def tool_jacobian(
        self, q: np.ndarray | torch.Tensor, tool: np.ndarray | torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Jacobians and poses of a frame rigidly fixed to the flange, from one FK pass.

        Parameters
        ----------
        q : array (B, 6)
            Joint angles.
        tool : array (4, 4)
            The tool frame's pose in the flange frame.

        Returns
        -------
        jacobian : tensor (B, 6, 6)
            Geometric Jacobians of the tool frame's origin, rows (v, omega), base frame.
        pose : tensor (B, 4, 4)
            The tool frame's poses in the base frame.
        """
        import pytorch_kinematics.transforms as tf

        q = torch.as_tensor(q, dtype=torch.float64).reshape(-1, 6)
        tool = torch.as_tensor(tool, dtype=torch.float64)
        # The chain ends at the flange's body: the tool is the flange offset composed with it.
        offset = tf.Transform3d(matrix=self.offset @ tool, dtype=torch.float64)
        return self.chain.jacobian(q, locations=offset, ret_eef_pose=True)
