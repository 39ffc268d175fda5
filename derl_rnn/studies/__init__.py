"""Running studies: the launcher every experiment trains through (``launcher``) and what the
scripts in experiments/ share, their command line, settings, sizes and tables (``experiment``)."""
