"""The Foxglove layout of an export (``layout.json``, made with foxglove-sdk's layouts API): the cameras with
their boxes on top, the 3D scene following the robot and the plots below."""

from __future__ import annotations

from typing import Any

from huron_data.exports.foxglove.options import import_foxglove

SCENE_TOPICS = ("/pedestrians", "/ar/detections", "/ar/anchors", "/graph", "/chain")


def foxglove_layout(
    cameras: list[str],
    *,
    tracks: bool = True,
    bumper: bool = True,
    base_frame: str = "base_link",
    aspects: dict[str, float] | None = None,
    panoramas: list[str] | tuple[str, ...] = (),
) -> str:
    """The layout JSON: cameras with their boxes on top (each as wide as its image's ``aspects`` W / H, then the
    ``panoramas`` of the dual-fisheye cameras, 2:1), the 3D scene (following the robot) and plots below."""
    import_foxglove()
    import foxglove.layouts as fl

    shares = aspects or {}
    images = [
        _image_panel(fl, cam, f"/camera/{cam}", round(float(shares.get(cam, 2.0 if cam == "spherical" else 1.0)), 3))
        for cam in cameras
    ]
    images += [_image_panel(fl, f"{cam} (panorama)", f"/camera/{cam}/panorama", 2.0) for cam in panoramas]
    bottom = fl.SplitContainer(
        direction="row",
        items=[
            fl.SplitItem(proportion=2, content=_scene_panel(fl, base_frame)),
            fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=_plots(fl, tracks, bumper))),
        ],
    )
    rows = [fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="row", items=images))] if images else []
    rows.append(fl.SplitItem(proportion=3, content=bottom))
    return fl.Layout(content=fl.SplitContainer(direction="column", items=rows)).to_json()


def _image_panel(fl: Any, title: str, prefix: str, proportion: float) -> Any:
    """An image panel of ``<prefix>/image`` with ``<prefix>/boxes`` drawn on it."""
    return fl.SplitItem(
        content=fl.ImagePanel(
            title=title,
            config=fl.ImageConfig(
                image_mode=fl.ImageModeConfig(
                    image_topic=f"{prefix}/image",
                    annotations={f"{prefix}/boxes": fl.ImageAnnotationSettings(visible=True)},
                )
            ),
        ),
        proportion=proportion,
    )


def _scene_panel(fl: Any, base_frame: str) -> Any:
    """The 3D panel: the scan, the path and the scene updates, seen from above, following ``base_frame``."""
    topics: dict[str, Any] = {
        "/scan": fl.BaseRendererLaserScanTopicSettings(
            visible=True, point_size=3.0, color_mode="flat", flat_color="#00aaff"
        ),
        "/robot/path": fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.05),
        **{t: fl.BaseRendererSceneUpdateTopicSettings(visible=True) for t in SCENE_TOPICS},
    }
    return fl.ThreeDeePanel(
        title="scene (odom)",
        config=fl.ThreeDeeConfig(
            follow_tf=base_frame,
            topics=topics,
            camera_state=fl.ThreeDeeCameraState(perspective=False, distance=25.0, phi=0.0, theta_offset=0.0),
        ),
    )


def _plots(fl: Any, tracks: bool, bumper: bool) -> list[Any]:
    """The plots: the velocities; the nearest pedestrian's distance with ``tracks``; the bumper with ``bumper``."""
    series = [
        fl.PlotSeries(value="/robot/velocity.v", label="v [m/s]"),
        fl.PlotSeries(value="/robot/velocity.omega", label="omega [rad/s]"),
    ]
    plots = [fl.SplitItem(content=fl.PlotPanel(title="velocity", config=fl.PlotConfig(paths=series)))]
    if tracks:
        nearest = fl.PlotSeries(value="/pedestrians/nearest.distance_m", label="nearest pedestrian [m]")
        plots.append(
            fl.SplitItem(content=fl.PlotPanel(title="nearest pedestrian [m]", config=fl.PlotConfig(paths=[nearest])))
        )
    if bumper:
        sides = [fl.PlotSeries(value="/bumper.left", label="left"), fl.PlotSeries(value="/bumper.right", label="right")]
        plots.append(fl.SplitItem(content=fl.PlotPanel(title="bumper", config=fl.PlotConfig(paths=sides))))
    return plots


__all__ = ["foxglove_layout"]
