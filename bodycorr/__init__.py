"""bodycorr: landmark-free dense correspondence between a rigged human template and body scans."""
__version__ = "0.1.0"
