"""The studio's HTTP server (aiohttp): the page, its static files and the JSON API of docs/studio.md.

Every handler that touches a scan runs in a worker thread, so the server
answers status requests while a method runs.  Errors are JSON
``{"error": "..."}`` with the status of :class:`~stoneline.studio.jobs.Refused`.
"""

from __future__ import annotations

import asyncio
import json
from importlib.resources import files
from pathlib import Path

from aiohttp import web

from stoneline.studio.jobs import Refused, Studio

__all__ = ["make_app", "serve"]

_TYPES = {".html": "text/html", ".js": "text/javascript", ".css": "text/css"}
#: The page's files (``static/``: the page, its style, its ES modules), the only ones ``/static/`` serves.
STATIC = tuple(sorted(p.name for p in (files("stoneline.studio") / "static").iterdir()
                      if p.is_file() and Path(p.name).suffix in _TYPES))
_FILE_TYPES = {".svg": "image/svg+xml", ".pdf": "application/pdf", ".png": "image/png", ".json": "application/json",
               ".dxf": "application/dxf", ".ply": "application/octet-stream", ".obj": "text/plain"}
STUDIO_KEY = web.AppKey("studio", Studio)


def _static(name: str) -> bytes:
    return (files("stoneline.studio") / "static" / name).read_bytes()


@web.middleware
async def _errors(request, handler):
    try:
        return await handler(request)
    except Refused as exc:
        return web.json_response({"error": str(exc)}, status=exc.status)
    except web.HTTPException as exc:
        if exc.status >= 400:
            return web.json_response({"error": exc.reason}, status=exc.status)
        raise


async def _body(request) -> dict:
    try:
        obj = await request.json()
    except (json.JSONDecodeError, UnicodeDecodeError, ValueError):
        raise Refused(400, "the request body must be JSON") from None
    if not isinstance(obj, dict):
        raise Refused(400, "the request body must be a JSON object")
    return obj


def _in_thread(func, *args):
    return asyncio.get_running_loop().run_in_executor(None, func, *args)


def make_app(studio: Studio) -> web.Application:
    """The aiohttp application of ``studio``: the page at ``/``, the API under ``/api``."""
    app = web.Application(middlewares=[_errors], client_max_size=studio.max_upload + (1 << 20))
    app[STUDIO_KEY] = studio
    s = studio
    r = web.RouteTableDef()

    @r.get("/")
    async def page(request):
        return web.Response(body=_static("index.html"), content_type="text/html")

    @r.get("/static/{name}")
    async def static(request):
        name = request.match_info["name"]
        if name not in STATIC:
            raise Refused(404, f"{name}: no such file")
        return web.Response(body=_static(name), content_type=_TYPES[Path(name).suffix])

    @r.get("/api/files")
    async def listing(request):
        return web.json_response(s.listing(request.query.get("dir", "")))

    @r.post("/api/upload")
    async def upload(request):
        name = request.query.get("name", "")
        chunks = []
        size = 0
        async for chunk in request.content.iter_chunked(1 << 20):
            size += len(chunk)
            if size > s.max_upload:
                raise Refused(413, f"upload {name}: larger than the limit of {s.max_upload} bytes")
            chunks.append(chunk)
        path = await _in_thread(s.save_upload, name, chunks)
        body = {"options": {}}
        if request.query.get("options"):
            try:
                body["options"] = json.loads(request.query["options"])
            except json.JSONDecodeError:
                raise Refused(400, "options must be JSON") from None
        job = s.open(None, body["options"], uploaded=path)
        return web.json_response({"id": job.id}, status=201)

    @r.post("/api/jobs")
    async def create(request):
        body = await _body(request)
        if "path" not in body:
            raise Refused(400, 'give {"path": ..., "options": {...}}')
        job = s.open(body["path"], body.get("options") or {})
        return web.json_response({"id": job.id}, status=201)

    @r.get("/api/jobs")
    async def all_jobs(request):
        return web.json_response([j.status() for j in s.jobs.values()])

    @r.get("/api/jobs/{id}")
    async def status(request):
        return web.json_response(s.job(request.match_info["id"]).status())

    @r.delete("/api/jobs/{id}")
    async def close(request):
        s.close_job(s.job(request.match_info["id"]))
        return web.json_response({"closed": request.match_info["id"]})

    @r.post("/api/jobs/{id}/options")
    async def options(request):
        job = s.job(request.match_info["id"])
        body = await _body(request)
        return web.json_response(s.rerun(job, body.get("options") or {}).status())

    @r.post("/api/jobs/{id}/cancel")
    async def cancel(request):
        return web.json_response(s.cancel(s.job(request.match_info["id"])).status())

    @r.get("/api/jobs/{id}/lines")
    async def lines(request):
        job = s.job(request.match_info["id"])
        return web.json_response(await _in_thread(s.lines, job))

    @r.get("/api/jobs/{id}/points")
    async def points(request):
        job = s.job(request.match_info["id"])
        data, head = await _in_thread(s.points, job)
        return web.Response(body=data, content_type="application/octet-stream",
                            headers={"X-Stoneline-Points": json.dumps(head)})

    @r.get("/api/jobs/{id}/viewer.html")
    async def viewer(request):  # the 3D view: viewer.html's own WebGL page, of the run's points and lines
        job = s.job(request.match_info["id"])
        return web.Response(body=await _in_thread(s.viewer_html, job), content_type="text/html")

    @r.post("/api/jobs/{id}/edits")
    async def edits(request):
        job = s.job(request.match_info["id"])
        body = await _body(request)
        return web.json_response(await _in_thread(s.edit, job, body))

    @r.get("/api/jobs/{id}/sheet.svg")
    async def sheet(request):
        job = s.job(request.match_info["id"])
        return web.Response(body=await _in_thread(s.sheet_svg, job), content_type="image/svg+xml")

    @r.get("/api/jobs/{id}/files/{name}")
    async def file(request):
        job = s.job(request.match_info["id"])
        name = request.match_info["name"]
        path = await _in_thread(s.file, job, name)
        return web.Response(body=path.read_bytes(),
                            content_type=_FILE_TYPES.get(path.suffix, "application/octet-stream"),
                            headers={"Content-Disposition": f'attachment; filename="{name}"'})

    @r.post("/api/jobs/{id}/export")
    async def export(request):
        job = s.job(request.match_info["id"])
        body = await _body(request)
        names, row = await _in_thread(s.export, job, body.get("folder", ""))
        return web.json_response({"folder": body.get("folder"), "files": names, "catalogue_row": row})

    @r.get("/api/catalogues")
    async def catalogues(request):
        return web.json_response(await _in_thread(s.catalogues))

    app.add_routes(r)

    async def _shutdown(app):
        studio.close()

    app.on_shutdown.append(_shutdown)
    return app


def serve(root, *, file: str | None = None, host: str = "127.0.0.1", port: int = 8765,
          open_browser: bool = True) -> None:
    """Run the studio on ``host:port`` until interrupted; open ``file`` (under ``root``) at once if given.

    The address is bound before anything is said or opened: a port in use
    is an :class:`~stoneline.errors.InvalidParameterError` naming it.
    """
    from stoneline.errors import InvalidParameterError

    studio = Studio(root)

    async def main():
        runner = web.AppRunner(make_app(studio))
        await runner.setup()
        try:
            await web.TCPSite(runner, host, port).start()
        except OSError as exc:
            await runner.cleanup()
            raise InvalidParameterError(f"port {port}: cannot listen on {host}:{port} "
                                        f"({exc.strerror or exc}); choose another port",
                                        params=("port", "port")) from None
        url = f"http://{host}:{port}/"
        if file is not None:
            url += f"#job={studio.open(file).id}"
        print(f"stoneline studio: {url} (serving {studio.root}; Ctrl+C stops it)", flush=True)
        if open_browser:
            import webbrowser

            webbrowser.open(url)
        try:
            await asyncio.Event().wait()
        finally:
            await runner.cleanup()

    try:
        asyncio.run(main())
    finally:
        studio.close()
