"""Helpers every part of stairloc uses: user-facing errors, atomic file writes, YAML mappings.

They live at the bottom of the runtime package because ``stairloc.inference`` imports nothing
else of the project; ``data``, ``training``, ``export`` and the CLI take them from here. This
package imports nothing of stairloc itself.
"""
