// lfm-serve's URL scheme, as `src/routes.rs` names it (a test there reads
// this file and compares). `{name}` is an archive's name without `.lfm`.

export const ROUTES = {
  health: '/healthz',
  list: '/api/archives',
  file: '/archives/{name}.lfm',
  manifest: '/api/archives/{name}',
  stream: '/api/archives/{name}/stream',
  poster: '/api/archives/{name}/poster',
};

/**
 * The path of route `kind` for archive `name`, relative to the page's folder
 * (no leading slash), so the viewer works under any prefix.
 */
export function route(kind, name = '') {
  return ROUTES[kind].slice(1).replace('{name}', encodeURIComponent(name));
}

/**
 * An archive URL as the viewer reads it: { file, stream }. lfm-serve's
 * stream route (any prefix, any query) is read as a stream, and resumed by
 * ranges of the same archive's file route; anything else by ranges.
 */
export function archiveSources(src, base) {
  const url = new URL(src, base);
  const [before, after] = ROUTES.stream.split('{name}');
  const path = url.pathname;
  const at = path.lastIndexOf(before);
  if (at >= 0 && path.endsWith(after) && path.length > at + before.length + after.length) {
    const name = path.slice(at + before.length, path.length - after.length);
    if (!name.includes('/')) {
      const file = new URL(url.href);
      file.pathname = path.slice(0, at) + ROUTES.file.replace('{name}', name);
      file.search = '';
      file.hash = '';
      return { file: file.href, stream: url.href };
    }
  }
  return { file: url.href, stream: null };
}
