"""Every picture of detection, tracking and flight.

``detection``  Ξ in colour, overlays of the opening against the truth (green G∩O, yellow missed, red false), PNG/MP4 writing
``flow``       Middlebury colour coding of optical flow
``flight``     onboard video with overlays, trajectory plot
``figures``    the report's grids and plots (matplotlib)
"""
