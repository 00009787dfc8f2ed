"""Learning the offline controller: datasets (format, validating loader, atomic writer), data collection on
any plant, LSTM training with early stopping, checkpoints."""

from ._checkpoint import load_checkpoint as load_checkpoint
from ._checkpoint import load_population_checkpoint as load_population_checkpoint
from ._checkpoint import save_population_checkpoint as save_population_checkpoint
from ._checkpoint import save_checkpoint as save_checkpoint
from ._collect import collect as collect
from ._collect import collect_batch as collect_batch
from ._dataset import Dataset as Dataset
from ._dataset import DatasetWriter as DatasetWriter
from ._dataset import load_dataset as load_dataset
from ._dataset import save_dataset as save_dataset
from ._train import TrainConfig as TrainConfig
from ._train import train_lstm as train_lstm
from ._train_population import PopulationTrainResult as PopulationTrainResult
from ._train_population import population_member as population_member
from ._train_population import stack_segments as stack_segments
from ._train_population import train_population as train_population
