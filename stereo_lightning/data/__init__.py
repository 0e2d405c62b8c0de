"""Data for training: the uint8 memmap cache (numpy only, `cache`) and the DataModules
(`datamodules`, torch + Lightning). Import the submodule you need."""
