"""Operators manage tokens: ``GET/POST /api/tokens``, ``DELETE /api/tokens/{id}``.

The plaintext of a new token appears once, in the 201 answer; only its sha256 is stored.
Revoking the last operator token is refused (409): nobody could administer the robot any more.
Revoking a token also ends every browser login session made with it.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Request, status
from pydantic import BaseModel, Field
from sqlalchemy import func, select

from app import auth
from app.api.deps import OperatorDep, SessionDep
from app.api.schemas import MAX_ID
from app.models import Token

router = APIRouter(prefix="/api/tokens", tags=["tokens"])


class TokenIn(BaseModel):
    role: auth.Role
    label: str = Field("", max_length=200)


class TokenOut(BaseModel):
    id: int
    role: auth.Role
    label: str
    created_at: datetime
    last_used: datetime | None
    current: bool = Field(description="the token making this request")


class TokenCreated(TokenOut):
    token: str = Field(description="shown only in this answer; store it now")


def _out(row: Token, user: auth.Principal) -> TokenOut:
    return TokenOut(id=row.id, role=row.role, label=row.label, created_at=row.created_at,  # type: ignore[arg-type]
                    last_used=row.last_used, current=row.id == user.token_id)


@router.get("")
def list_tokens(session: SessionDep, user: OperatorDep) -> list[TokenOut]:
    return [_out(t, user) for t in session.scalars(select(Token).order_by(Token.id))]


@router.post("", status_code=status.HTTP_201_CREATED)
def create_token(body: TokenIn, request: Request, user: OperatorDep) -> TokenCreated:
    if body.label.strip() in (auth.ENV_LABEL, auth.INITIAL_LABEL):
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=f"label {body.label!r} is reserved")
    row, token = auth.create_token(request.app.state.sessions, body.role, body.label)
    return TokenCreated(**_out(row, user).model_dump(), token=token)


@router.delete("/{token_id}", status_code=status.HTTP_204_NO_CONTENT,
               responses={404: {"description": "no such token"}, 409: {"description": "last operator token"}})
def revoke_token(token_id: Annotated[int, Path(ge=1, le=MAX_ID)], session: SessionDep, user: OperatorDep) -> None:
    row = session.get(Token, token_id)
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no token {token_id}")
    if row.role == "operator":
        operators = session.scalar(select(func.count()).select_from(Token).where(Token.role == "operator"))
        if operators <= 1:
            raise HTTPException(status.HTTP_409_CONFLICT, detail="refusing to revoke the last operator token")
    auth.delete_token_sessions(session, row.id)  # its browser logins end with it
    session.delete(row)
    session.commit()
