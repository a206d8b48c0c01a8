"""deltamap_client: a vehicle-side and map-maker client for deltamapd.

Standard library only; numpy is used when it is installed (arrays in and
out), never required. Frames may be given as a path to a ``.npy`` file, a
numpy array, or a list of lists of numbers.

    from deltamap_client import Client
    c = Client("http://127.0.0.1:8080", api_key=None)
    c.create_map("nordland", dim=2048, delta_length=4, pca_components=0)
    c.upload_traverse("nordland", "summer", "summer_pixels_u8.npy")   # chunked, resumable, waits for the build
    winter = NpyFile("winter_pixels_u8.npy")
    s = c.open_session("nordland")
    for seq in range(0, len(winter), 10):
        for frame in s.post(winter.slice(seq, 10)):      # retried with the same seq if the link drops
            print(frame["status"], frame["match"])
"""

from .client import Client, DeltamapError, NpyFile, Session, read_npy_header

__all__ = ["Client", "DeltamapError", "NpyFile", "Session", "read_npy_header"]
__version__ = "0.1.0"
