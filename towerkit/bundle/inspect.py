"""A human summary of a bundle (what `towerkit bundle inspect` prints), as titled lists of (label, value)."""

from __future__ import annotations

from typing import Any

from towerkit.bundle.load import Bundle


def _shape(spec: Any) -> str:
    return f"{spec.name} {spec.dtype}[{', '.join(str(d) for d in spec.shape)}]"


def _metric_lines(metrics: dict[str, Any]) -> list[tuple[str, str]]:
    rows = []
    test = metrics.get("test")
    if isinstance(test, dict):
        for key in ("n", "mean_error_m", "median_error_m", "p95_error_m", "mape_pct", "euclidean_m_mean"):
            if key in test:
                value = test[key]
                rows.append((f"test {key}", f"{value:.2f}" if isinstance(value, float) else str(value)))
    for name in ("evaluation", "report", "metrics"):
        if name in metrics:
            rows.append((name, f"{len(metrics[name])} entries (see manifest.json)"))
    return rows or [("metrics", "none recorded")]


def _sigma_lines(metrics: dict[str, Any]) -> list[tuple[str, str]]:
    """The per-frame error the temporal estimators trust (validation RMS along the runway per bin; one camera's
    estimates apart when the run scored them): what a track filter or box EKF made from this bundle assumes."""
    from towerkit.track.config import measurement_noise_from_metrics

    noise = measurement_noise_from_metrics(metrics, scale=1.0)
    if noise is None:
        return [("seed sigma", "no validation table: the track filter uses towerkit's default table")]

    def per_bin(column: tuple[float, ...]) -> str:
        return ", ".join(f"{edge:g} NM {value:.0f}" for edge, value in zip(noise.bins_nm, column))

    rows = [("validation RMS along, m", per_bin(noise.along_sigma_m))]
    if noise.one_view_along_sigma_m is not None:
        rows.append(("  one camera alone, m", per_bin(noise.one_view_along_sigma_m)))
    return rows


def summary_rows(bundle: Bundle) -> dict[str, list[tuple[str, str]]]:
    """Sections of the summary: bundle, airport, cameras, models, detector, training."""
    m = bundle.manifest
    total = sum(f.size_bytes for f in m.files)
    runway = bundle.airport.runway(m.airport.runway)
    sections: dict[str, list[tuple[str, str]]] = {
        "bundle": [
            ("location", f"{bundle.location} ({bundle.files.kind})"),
            ("schema", f"{m.format} {m.schema_version}, towerkit {m.towerkit_version}"),
            ("created", m.created_utc),
            ("files", f"{len(m.files)} + manifest, {total / 1024:.0f} KiB"),
        ],
        "airport": [
            ("airport", f"{bundle.airport.icao} {bundle.airport.name}"),
            ("runway", f"{m.airport.runway}, course {runway.course_deg:.1f} deg, threshold "
                       f"{runway.threshold.lat_deg:.6f}, {runway.threshold.lon_deg:.6f}"),
            ("descriptor sha256", m.airport.sha256[:16] + "..."),
        ],
        "cameras": [
            (c.id, f"{c.width_px}x{c.height_px} at {c.fps:g} fps, az {cam.orientation.azimuth_deg:.1f} deg, "
                   f"hfov {cam.intrinsics.hfov_deg:.2f} deg, sha256 {c.sha256[:12]}...")
            for c, cam in zip(m.cameras, bundle.cameras)
        ],
        "models": [
            *((c.calibration.path, f"{', '.join(map(_shape, c.calibration.inputs))} -> "
                                   f"{', '.join(map(_shape, c.calibration.outputs))}, opset {c.calibration.opset}")
              for c in m.cameras),
            (m.estimator.path, f"{', '.join(map(_shape, m.estimator.inputs))} -> "
                               f"{', '.join(map(_shape, m.estimator.outputs))}, opset {m.estimator.opset}"),
            ("outputs", f"{', '.join(m.output.names)} (runway frame; height {'yes' if m.output.with_height else 'no'})"),
        ],
        "detector": [
            ("backend", f"{bundle.detector.backend} (mode {bundle.detector.mode})"),
            ("settings", str(bundle.detector.settings or "defaults")),
            ("tiling", f"tile {bundle.detector.tiling.tile_px} px, ROI tile {bundle.detector.tiling.roi_tile_px} px"),
        ],
        "training": [
            ("dataset", ", ".join(f"{k}={v}" for k, v in m.training.get("dataset", {}).items() if k != "split") or "unknown"),
            *_metric_lines(m.metrics),
            *_sigma_lines(m.metrics),
        ],
    }
    if bundle.detector.camera_settings:
        sections["detector"].append(("per camera", str(bundle.detector.camera_settings)))
    return sections
