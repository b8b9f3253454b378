"""Files in and out, below everything that runs: reading files with one-line errors
(:mod:`.readers`), writing them atomically (:mod:`.writers`), and the building blocks
of the file formats, with pydantic's errors as one line naming the dotted field
(:mod:`.filemodel`)."""
