"""Trajectory datasets: the flat :class:`Dataset`, readers/writers (Minari, HDF5, OGBench npz), validation."""
from madrep.data.dataset import Dataset
from madrep.data.readers import load_dataset, minari_root, resolve_source
from madrep.data.summary import dataset_summary, format_dataset_summary
from madrep.data.validate import validate_dataset
from madrep.data.writers import FORMATS, write_dataset

__all__ = [
    "Dataset",
    "FORMATS",
    "dataset_summary",
    "format_dataset_summary",
    "load_dataset",
    "minari_root",
    "resolve_source",
    "validate_dataset",
    "write_dataset",
]
