# Reader of the swell-hpc text packing, shared by the peer scripts (plain Python, no Yade needed).
#
# Format: one grain per line "x y z r" (SI), '#' comments, and one "# box xmin ymin zmin xmax ymax
# zmax" header giving the six walls.


class PackingError(ValueError):
    pass


def read_packing(path):
    """Returns (grains, box): grains as (x, y, z, r) tuples, box as [xmin, ymin, zmin, xmax, ymax, zmax]."""
    grains, box = [], None
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            s = line.strip()
            if not s:
                continue
            if s.startswith('#'):
                w = s[1:].split()
                if w and w[0] == 'box':
                    if len(w) != 7:
                        raise PackingError("%s:%d: '# box' needs 6 numbers" % (path, lineno))
                    box = [float(v) for v in w[1:]]
                continue
            w = s.split()
            if len(w) != 4:
                raise PackingError("%s:%d: expected 'x y z r'" % (path, lineno))
            grains.append(tuple(float(v) for v in w))
    if box is None:
        raise PackingError("%s: no '# box xmin ymin zmin xmax ymax zmax' line" % path)
    if not grains:
        raise PackingError("%s: no grains" % path)
    return grains, box
