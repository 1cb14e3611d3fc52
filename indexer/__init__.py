"""Offline indexer: sparse coding, temporal pyramid descriptors, index bundles."""
