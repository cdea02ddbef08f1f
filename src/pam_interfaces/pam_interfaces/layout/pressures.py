"""The pressure arrays (``pressure_commands``, ``muscle_pressures``): ``std_msgs/Float64MultiArray``.

Labelled joint × muscle, Pa gauge, right then left.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from pam_interfaces import topics
from pam_interfaces.layout.checks import ArrayLike, FloatArray, MessageError, _check_finite, _doubles, _msg

if TYPE_CHECKING:  # pragma: no cover - typing only
    from std_msgs.msg import Float64MultiArray


def pack_pressures(values: ArrayLike, out: Float64MultiArray | None = None) -> Float64MultiArray:
    """Pack per-muscle gauge pressures into a labelled ``Float64MultiArray``.

    Parameters
    ----------
    values : array_like, shape (n, 2) or (2n,)
        Pressures [Pa gauge]; row i is joint i, column 0 the right muscle, column 1
        the left. A flat vector is read as ``[P_R1, P_L1, P_R2, P_L2, ...]``.
    out : std_msgs.msg.Float64MultiArray, optional
        A message to refill (a publisher's pre-allocated one, already published: rclpy
        serialises on ``publish``): used when its layout is exactly the one for n joints,
        otherwise a new message is returned.

    Returns
    -------
    std_msgs.msg.Float64MultiArray
        With ``layout.dim = [("joint", n, 2n), ("muscle", 2, 2)]``, ``data_offset = 0``
        (``out`` itself when it was reused).

    Raises
    ------
    MessageError
        If the values are not numeric, have the wrong shape, or are not finite.
    """
    arr = as_pressure_array(values, None, "pressures to pack")
    n = arr.shape[0]
    if out is not None and _is_pressure_layout(out.layout, n):
        out.data = _doubles(arr)
        return out
    dimension = _msg("std_msgs.msg", "MultiArrayDimension")
    layout = _msg("std_msgs.msg", "MultiArrayLayout")(
        dim=[
            dimension(label=topics.JOINT_DIM_LABEL, size=n, stride=2 * n),
            dimension(label=topics.MUSCLE_DIM_LABEL, size=2, stride=2),
        ],
        data_offset=0,
    )
    return _msg("std_msgs.msg", "Float64MultiArray")(layout=layout, data=_doubles(arr))


def _is_pressure_layout(layout: Any, n: int) -> bool:
    """Whether ``layout`` is exactly the pressure layout for n joints."""
    dims = layout.dim
    if len(dims) != 2 or layout.data_offset != 0:
        return False
    joint, muscle = dims
    return (joint.label == topics.JOINT_DIM_LABEL and joint.size == n and joint.stride == 2 * n
            and muscle.label == topics.MUSCLE_DIM_LABEL and muscle.size == 2 and muscle.stride == 2)


def as_pressure_array(
    values: ArrayLike, n_joints: int | None = None, what: str = "pressures"
) -> FloatArray:
    """Return per-muscle pressures as a finite (n, 2) float64 array (a new copy).

    Parameters
    ----------
    values : array_like, shape (n, 2) or (2n,)
        Pressures [Pa gauge], right then left per joint.
    n_joints : int, optional
        Required number of joints.
    what : str, optional
        Name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (n, 2)

    Raises
    ------
    MessageError
        If not numeric, of the wrong shape or size, or not finite.
    """
    try:
        arr = np.array(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:  # OverflowError: an int beyond the float range
        raise MessageError(f"{what} are not numeric: {exc}") from None
    if arr.ndim == 1 and arr.shape[0] % 2 == 0 and arr.shape[0] > 0:
        arr = arr.reshape(-1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise MessageError(
            f"{what} must have shape (n, 2) or (2n,) with n >= 1, got shape {arr.shape}"
        )
    if n_joints is not None and arr.shape[0] != n_joints:
        raise MessageError(
            f"{what} have {arr.shape[0]} joints ({arr.size} values), expected {n_joints} "
            f"joints ({2 * n_joints} values)"
        )
    _check_finite(arr, what)
    return arr


def unpack_pressures(
    msg: Any,
    n_joints: int | None,
    limits: tuple[ArrayLike, ArrayLike] | None = None,
) -> FloatArray:
    """Validate and unpack a pressure ``Float64MultiArray``.

    Parameters
    ----------
    msg : std_msgs.msg.Float64MultiArray
        A ``pressure_commands`` or ``muscle_pressures`` message.
    n_joints : int or None
        Number of joints expected; ``None`` accepts whatever size the layout
        declares (for generic tools such as recorders).
    limits : (p_min, p_max), optional
        Inclusive bounds [Pa gauge], each a scalar or array broadcastable to
        (n, 2). Values outside raise; they are not clamped (clamping is the
        :class:`~pam_interfaces.runtime.command_guard.CommandGuard`'s job).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Pressures [Pa gauge]; column 0 right, column 1 left.

    Raises
    ------
    MessageError
        On missing or mislabelled dims, sizes or strides that disagree with the
        data length, a non-zero ``data_offset``, wrong length, NaN/Inf, or values
        outside ``limits``.
    """
    dims = list(msg.layout.dim)
    if len(dims) != 2:
        raise MessageError(
            f"pressure array must have 2 layout dims ('{topics.JOINT_DIM_LABEL}', "
            f"'{topics.MUSCLE_DIM_LABEL}'), got {len(dims)}: {[d.label for d in dims]}"
        )
    jdim, mdim = dims
    if jdim.label != topics.JOINT_DIM_LABEL or mdim.label != topics.MUSCLE_DIM_LABEL:
        raise MessageError(
            f"pressure array dims must be labelled ['{topics.JOINT_DIM_LABEL}', "
            f"'{topics.MUSCLE_DIM_LABEL}'], got [{jdim.label!r}, {mdim.label!r}]"
        )
    n = int(jdim.size)
    if n < 1:
        raise MessageError(f"pressure array declares {n} joints; at least 1 is required")
    if n_joints is not None and n != n_joints:
        raise MessageError(f"pressure array declares {n} joints, expected {n_joints}")
    if int(mdim.size) != topics.MUSCLES_PER_JOINT:
        raise MessageError(f"pressure array dim 'muscle' must have size 2, got {mdim.size}")
    if int(jdim.stride) != 2 * n or int(mdim.stride) != 2:
        raise MessageError(
            f"pressure array strides must be ({2 * n}, 2) for {n} joints, "
            f"got ({jdim.stride}, {mdim.stride})"
        )
    if int(msg.layout.data_offset) != 0:
        raise MessageError(f"pressure array data_offset must be 0, got {msg.layout.data_offset}")
    data = np.asarray(msg.data, dtype=np.float64)
    if data.ndim != 1 or data.shape[0] != 2 * n:
        raise MessageError(
            f"pressure array must hold {2 * n} values for {n} joints, got {data.size}"
        )
    arr = data.reshape(n, 2).copy()
    if not np.isfinite(arr).all():  # labels are only built for the error message
        _check_finite(arr, "pressure array", topics.muscle_labels(topics.default_joint_names(n)))
    if limits is not None:
        labels = topics.muscle_labels(topics.default_joint_names(n))
        p_min = np.broadcast_to(np.asarray(limits[0], dtype=np.float64), arr.shape)
        p_max = np.broadcast_to(np.asarray(limits[1], dtype=np.float64), arr.shape)
        out = (arr < p_min) | (arr > p_max)
        if out.any():
            i = int(np.flatnonzero(out.ravel())[0])
            raise MessageError(
                f"pressure {arr.ravel()[i]:.6g} Pa at {labels[i]} is outside "
                f"[{p_min.ravel()[i]:.6g}, {p_max.ravel()[i]:.6g}] Pa "
                f"({int(out.sum())} value(s) out of range)"
            )
    return arr
