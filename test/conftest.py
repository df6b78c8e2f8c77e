"""Shared test set-up: puts this directory on sys.path for the helper modules."""

import os

from tirecav_core.parameters import ModelConfig

#: The seed's model (config/seed_molisani_2004.yaml): every seed-based check runs on it.
SEED_PRESET_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                                'seed_molisani_2004.yaml')
SEED = ModelConfig.from_yaml(SEED_PRESET_PATH)
