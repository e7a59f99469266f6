"""Developer tools of the project (screenshots, browser drivers); never imported by the app."""
