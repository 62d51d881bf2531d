"""The case files of the repository's cases/, installed with the package as ``shearband.cases``
(``shearband cases`` lists them; ``shearband run NAME`` finds one by name)."""
