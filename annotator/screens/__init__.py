"""The app's pages, one file each: Tracks, Annotate, Library, Agreement, Validate, Export (views only)."""
