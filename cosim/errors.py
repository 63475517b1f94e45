class CosimError(Exception):
    """A problem the user can fix: the message is one line naming the file, component, variable
    or time concerned (a problem list may follow on further lines). The CLI prints it without a
    traceback."""


def exit_code(action, debug):
    """Run a command line's `action()` and turn what it raises into an exit code: 1 and one line
    on stderr for a CosimError or an unforeseen failure (the traceback only when `debug`)."""
    import sys
    try:
        action()
    except CosimError as e:
        if debug:
            raise
        print(f"error: {e}", file=sys.stderr)
        return 1
    except Exception as e:      # a bug or an unforeseen failure: still one line unless --debug
        if debug:
            raise
        print(f"error: {type(e).__name__}: {e} (run with --debug for the traceback)", file=sys.stderr)
        return 1
    return 0
