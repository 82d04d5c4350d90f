"""seapath: an integrated GNSS/MRU navigation service for ships."""
__version__ = "0.1.0"
