"""
Pictures of routes and fronts, written as PNG files.

matplotlib is imported only when a picture is drawn, and only through its
object-oriented API with the Agg canvas (no pyplot, no global backend
switch), so the core never needs matplotlib and drawing never opens a
window.  Maps are drawn with row 0 at the BOTTOM (``origin='lower'``), the
world's y-up frame: cell ``(row, col)`` is the square ``[col, col + 1] x
[row, row + 1]`` (or its world extent when ``frame`` is given).
"""

import math
import os

import numpy as np

from ..errors import InvalidParameter

__all__ = ['plot_front', 'plot_routes']


def _figure(width, height):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(width, height), dpi=100, layout='constrained')
    FigureCanvasAgg(fig)
    return fig


def _cells(value, name):
    """Return ``value`` (one cell or a sequence of cells) as an int array (N, 2)."""
    arr = np.asarray(value)
    if arr.ndim == 1 and arr.shape[0] == 2:
        arr = arr[None]
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidParameter(f'{name}: expected a (row, col) cell or a sequence of cells, '
                               f'got shape {arr.shape}')
    return arr.astype(np.float64)


def plot_routes(path, free, cost, routes, coverage=None, goals=None, start=None, title='', *,
                frame=None, highlight=None):
    """
    Draw the map, its cost, the coverage area and every route; write a PNG.

    Parameters
    ----------
    path : str or path-like
        The PNG file to write.
    free : array_like of bool, shape (H, W)
        Free cells; obstacles are drawn dark.
    cost : array_like, shape (H, W) or (K, H, W), or None
        Terrain cost, shaded (the first layer when there are several).
    routes : sequence of array_like (L, 2)
        Routes as ``(row, col)`` cells, in front order: coloured from the
        first (shortest) to the last route with one colormap.
    coverage : array_like of bool, shape (H, W), optional
        Cells on at least one Pareto-optimal path, highlighted.
    goals, start : cell or sequence of cells, optional
        Marked with stars and a circle.
    title : str
        Title of the picture.
    frame : tuple, optional
        ``(origin_x, origin_y, resolution)``: label the axes in world metres
        instead of cells.
    highlight : sequence of int, optional
        Indices of routes to mark (the alternatives): drawn thick, numbered
        in the legend; the other routes are drawn thin and faded.

    Returns
    -------
    str
        ``path``.

    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection
    from matplotlib.colors import ListedColormap, Normalize

    free = np.asarray(free, dtype=bool)
    if free.ndim != 2:
        raise InvalidParameter(f'free: expected shape (H, W), got {free.shape}')
    height, width = free.shape
    if frame is None:
        x0, y0, scale = 0.0, 0.0, 1.0
        unit = 'cell'
    else:
        x0, y0, scale = (float(v) for v in frame)
        unit = 'm'
    extent = (x0, x0 + width * scale, y0, y0 + height * scale)

    fig = _figure(8.0, 7.0)
    ax = fig.add_subplot()
    if cost is not None:
        layer = np.asarray(cost, dtype=np.float64)
        if layer.ndim == 3:
            layer = layer[0]
        if layer.shape != free.shape:
            raise InvalidParameter(f'cost: expected shape {free.shape}, got {layer.shape}')
        shaded = np.ma.masked_array(layer, mask=~free)
        image = ax.imshow(shaded, origin='lower', extent=extent, cmap='YlGn',
                          interpolation='nearest')
        fig.colorbar(image, ax=ax, shrink=0.75, label='terrain cost')
    else:
        ax.set_facecolor('white')
    ax.imshow(np.ma.masked_array(np.ones_like(free, dtype=float), mask=free), origin='lower',
              extent=extent, cmap=ListedColormap(['#262626']), interpolation='nearest',
              vmin=0, vmax=1)
    if coverage is not None:
        cover = np.asarray(coverage, dtype=bool)
        if cover.shape != free.shape:
            raise InvalidParameter(f'coverage: expected shape {free.shape}, got {cover.shape}')
        ax.imshow(np.ma.masked_array(np.ones_like(cover, dtype=float), mask=~cover),
                  origin='lower', extent=extent, cmap=ListedColormap(['#4fa3ff']), alpha=0.35,
                  interpolation='nearest', vmin=0, vmax=1)

    lines = []
    for i, route in enumerate(routes):
        cells = _cells(route, f'routes[{i}]')
        lines.append(np.column_stack([x0 + (cells[:, 1] + 0.5) * scale,
                                      y0 + (cells[:, 0] + 0.5) * scale]))
    marked = [] if highlight is None else [int(i) for i in highlight]
    if any(not 0 <= i < len(lines) for i in marked):
        raise InvalidParameter(f'highlight: expected route indices below {len(lines)}, '
                               f'got {marked}')
    if lines:
        norm = Normalize(0, max(len(lines) - 1, 1))
        cmap = colormaps['plasma']
        faded = highlight is not None
        collection = LineCollection(lines, colors=[cmap(norm(i)) for i in range(len(lines))],
                                    linewidths=0.8 if faded else 1.3,
                                    alpha=0.35 if faded else 0.85, zorder=3)
        ax.add_collection(collection)
        fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.75,
                     label='route along the front (0 = shortest)')
        for k, i in enumerate(marked):
            ax.plot(lines[i][:, 0], lines[i][:, 1], color='black', lw=4.2, alpha=0.9,
                    zorder=4, solid_capstyle='round')
            ax.plot(lines[i][:, 0], lines[i][:, 1], color=cmap(norm(i)), lw=2.6, zorder=4,
                    solid_capstyle='round', label=f'alternative {k + 1}: route #{i + 1}')
    for cells, marker, colour, label in ((goals, '*', '#ffd400', 'goal'),
                                         (start, 'o', '#00c853', 'start')):
        if cells is None:
            continue
        pts = _cells(cells, label)
        ax.scatter(x0 + (pts[:, 1] + 0.5) * scale, y0 + (pts[:, 0] + 0.5) * scale,
                   marker=marker, s=170 if marker == '*' else 80, c=colour,
                   edgecolors='black', linewidths=0.8, zorder=5, label=label)
    if goals is not None or start is not None or marked:
        ax.legend(loc='upper left', framealpha=0.85)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect('equal')
    ax.set_xlabel(f'x [{unit}]' if frame is not None else 'col')
    ax.set_ylabel(f'y [{unit}]' if frame is not None else 'row')
    if title:
        ax.set_title(title)
    fig.savefig(path, format='png')
    return os.fspath(path)


def _size(count):
    return 14.0 + 16.0 * math.log10(max(int(count), 1))


def plot_front(path, front, counts, labels=None, *, highlight=None):
    """
    Draw a Pareto front: length against cost, point size by path count; write a PNG.

    With two objectives the front is drawn as the staircase that bounds the
    region it dominates.  With three or more, the picture shows f1 against
    f2 only (coloured by f3) and says so in the title.

    Parameters
    ----------
    path : str or path-like
        The PNG file to write.
    front : array_like, shape (m, n)
        Front vectors, one per row (n >= 2), sorted by the first objective.
    counts : sequence of int, length m
        Number of optimal paths behind each vector (exact Python ints).
    labels : sequence of str, optional
        Axis names of the objectives (default ``length``, ``cost 1``...).
    highlight : sequence of int, optional
        Rows to mark (the alternatives): ringed and numbered.

    Returns
    -------
    str
        ``path``.

    """
    from matplotlib.lines import Line2D

    pts = np.asarray(front, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise InvalidParameter(f'front: expected shape (m, n) with n >= 2, got {pts.shape}')
    counts = list(counts)
    if len(counts) != pts.shape[0]:
        raise InvalidParameter(f'counts: expected {pts.shape[0]} values, got {len(counts)}')
    n = pts.shape[1]
    if labels is None:
        labels = ['length'] + [f'cost {k}' for k in range(1, n)]
    labels = list(labels)
    if len(labels) != n:
        raise InvalidParameter(f'labels: expected {n} names, got {len(labels)}')

    fig = _figure(7.0, 5.0)
    ax = fig.add_subplot()
    title = f'Pareto front: {pts.shape[0]} vectors, {sum(int(c) for c in counts)} optimal paths'
    if pts.shape[0] == 0:
        ax.text(0.5, 0.5, 'no path: empty front', ha='center', va='center',
                transform=ax.transAxes)
    else:
        sizes = [_size(c) for c in counts]
        if n == 2:
            order = np.argsort(pts[:, 0], kind='stable')
            ax.step(pts[order, 0], pts[order, 1], where='post', color='#7a7a7a', lw=1.0,
                    zorder=1)
            ax.scatter(pts[:, 0], pts[:, 1], s=sizes, c='#1f5fbf', alpha=0.75,
                       edgecolors='black', linewidths=0.4, zorder=2)
        else:
            sc = ax.scatter(pts[:, 0], pts[:, 1], s=sizes, c=pts[:, 2], cmap='viridis',
                            alpha=0.8, edgecolors='black', linewidths=0.4)
            fig.colorbar(sc, ax=ax, label=labels[2])
            title += f'\n({labels[0]} vs {labels[1]} of {n} objectives'
            title += ', colour = ' + labels[2] + ')'
        for k, i in enumerate([] if highlight is None else [int(i) for i in highlight]):
            if not 0 <= i < pts.shape[0]:
                raise InvalidParameter(f'highlight: expected rows below {pts.shape[0]}, '
                                       f'got {i}')
            ax.scatter(pts[i, 0], pts[i, 1], s=_size(counts[i]) + 160, facecolors='none',
                       edgecolors='#d62728', linewidths=2.0, zorder=3)
            ax.annotate(str(k + 1), (pts[i, 0], pts[i, 1]), xytext=(6, 6),
                        textcoords='offset points', color='#d62728', fontweight='bold')
        top = max(int(c) for c in counts)
        marks = [10 ** k for k in range(0, int(math.log10(max(top, 1))) + 1,
                                        max(1, (int(math.log10(max(top, 1))) + 1) // 4))]
        handles = [Line2D([], [], ls='', marker='o', markersize=math.sqrt(_size(m)),
                          markerfacecolor='#1f5fbf', markeredgecolor='black', alpha=0.75,
                          label=f'{m} path' + ('s' if m > 1 else '')) for m in marks]
        ax.legend(handles=handles, title='point size', loc='upper right', framealpha=0.85)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.grid(True, alpha=0.3)
    ax.set_title(title)
    fig.savefig(path, format='png')
    return os.fspath(path)
