"""The detection front end (paper §3–4; DESIGN §4–5).

Segments of the merged scan, their features, occupancy grids in the world frame over time,
the probability of new (Eq. 1–3) and the :class:`PeopleDetector` that runs them per frame;
the QFTR model and classifier live in :mod:`detection.qftr`, rule files in
:mod:`detection.rules`, the ``segments.csv`` table in :mod:`detection.segments_csv`.
"""

from detection.config import DetectionConfig
from detection.detector import Detections, PeopleDetector, Segment
from detection.errors import DetectionError
from detection.patterns import SegmentBatch
from detection.qftr import load_classifier
from detection.segments_csv import SEGMENT_COLUMNS, csv_header, segment_lines
from detection.truth import segment_true_class, segment_true_classes

__all__ = [
    "DetectionConfig", "DetectionError", "Detections", "PeopleDetector", "SEGMENT_COLUMNS",
    "Segment", "SegmentBatch", "csv_header", "load_classifier", "segment_lines",
    "segment_true_class", "segment_true_classes",
]
