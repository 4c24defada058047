"""Everything that produces a model bundle: datasets, torch modules, training, evaluation, export."""
