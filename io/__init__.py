"""Bytes at the edges: transports, telegram codecs and file readers (``seapath.io``)."""
